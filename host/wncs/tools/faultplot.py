"""The plot of a link-fault sweep (``wncs faults --plot``): a tool over :mod:`wncs.sim.faults` results."""
from __future__ import annotations

from matplotlib.figure import Figure

from wncs.errors import WncsError
from wncs.sim.faults import AXES, FaultPoint
from wncs.tools.report import save_figure

__all__ = ["plot_sweep"]


def plot_sweep(points: list[FaultPoint], path, title: str):
    """IAE ratio, motor stops and wrong actuations against each swept fault, one column per axis."""
    axes = [a for a in AXES if any(p.axis == a for p in points)]
    if not axes:
        raise WncsError("nothing to plot: the sweep is empty")
    fig = Figure(figsize=(3.2 * len(axes), 6.4))
    grid = fig.subplots(3, len(axes), squeeze=False, sharex="col")
    for j, a in enumerate(axes):
        pts = [p for p in points if p.axis == a]
        x = [p.value for p in pts]
        for i, (key, label) in enumerate((("iae_ratio", "IAE ratio (eq. 4.16 bound)"),
                                          ("motor_stops", "motor stops"), ("wrong", "wrong actuations"))):
            ax = grid[i][j]
            ax.plot(x, [getattr(p, key) for p in pts], "o-")
            if a == "ber" and all(v > 0 for v in x):
                ax.set_xscale("log")
            if j == 0:
                ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
        grid[2][j].set_xlabel(AXES[a][2] + (f" ({AXES[a][1]})" if AXES[a][1] else ""))
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)
