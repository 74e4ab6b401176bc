"""Fault sweeps of the emulated loop: IAE ratio, motor stops and wrong actuations against faults.

One sweep varies one fault of the link at a time on a base network (default ``p2p``) and runs
the generated C nodes in :func:`wncs.sim.emulator.simulate` for each value and seed:

=============  ==========================================  =================================
axis           network modifier                            values (default)
=============  ==========================================  =================================
``loss``       ``+loss=P`` (each frame, both directions)   0, 0.05, 0.1, 0.2, 0.3, 0.5
``ber``        ``+ber=P`` (each bit, both directions)      0, 1e-4, 3e-4, 1e-3, 3e-3
``outage``     ``+blackout=START:LEN`` (both directions,   0.1, 0.2, 0.5, 1, 2 s
               hold: released as a burst at its end)
``spikes``     ``+outage=0.5:MEAN:hold`` (delay spikes:    0.02, 0.05, 0.1, 0.2, 0.4 s
               held frames, released as a burst)
=============  ==========================================  =================================

Metrics per point (mean over the seeds): the IAE ratio of :func:`wncs.sim.scenarios.evaluate`
(IAE over the eq. 4.16 bound of the same run) and its ratio to the fault-free run of the same
seed; ``motor_stops`` (failsafe stops: sensor frames whose STOPPED bit rises); ``wrong``
(duties applied that the controller never sent, or answers to samples sent before a failsafe
stop: the emulator's actuation audit). Everything is reproducible from the seed.

The ``sensor`` sweep (:func:`run_sensor_sweep`) injects the motor's own faults instead
(:mod:`wncs.sim.sensorfault`: a cut encoder wire, an encoder stuck high or low, a blocked rotor, noise
on the encoder line) at several points of the profile, and reports the fault the plant's interlock
latched and how long after the fault the PWM was 0 for good (worst and mean over the runs).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from wncs.errors import WncsError
from wncs.registry import ControllerKind, DelayModel, NetworkPreset

__all__ = ["AXES", "FaultPoint", "axis_spec", "run_sweep", "format_table", "SENSOR_KINDS", "SENSOR_STARTS",
           "SensorPoint", "run_sensor_sweep", "format_sensor_table"]

#: axis -> (default values, unit, label)
AXES = {
    "loss": ((0.0, 0.05, 0.1, 0.2, 0.3, 0.5), "", "frame loss per direction"),
    "ber": ((0.0, 1e-4, 3e-4, 1e-3, 3e-3), "", "bit error rate"),
    "outage": ((0.1, 0.2, 0.5, 1.0, 2.0), "s", "one outage, length"),
    "spikes": ((0.02, 0.05, 0.1, 0.2, 0.4), "s", "delay spikes (0.5/s), mean"),
}

#: When the single outage of the ``outage`` axis starts (s): after the second setpoint step.
OUTAGE_START_S = 7.0


@dataclass
class FaultPoint:
    """One point of a sweep (means over the seeds)."""

    axis: str
    value: float
    network: str
    iae_ratio: float
    iae_vs_clean: float
    motor_stops: float
    wrong: float
    stopped_s: float
    seeds: int

    def to_dict(self) -> dict:
        return asdict(self)


def axis_spec(base: str, axis: str, value: float) -> str:
    """The network spec of one sweep point."""
    if axis == "loss":
        return f"{base}+loss={value:g}" if value else base
    if axis == "ber":
        return f"{base}+ber={value:g}" if value else base
    if axis == "outage":
        return f"{base}+blackout={OUTAGE_START_S:g}:{value:g}:hold"
    if axis == "spikes":
        return f"{base}+outage=0.5:{value:g}:hold"
    raise WncsError(f"unknown fault axis {axis!r}; choose one of {', '.join(AXES)}")


def run_sweep(design: dict, axes=tuple(AXES), base: str = NetworkPreset.P2P, seeds=(0, 1), duration: float = 20.0,
              board: str = "due", controller: str = ControllerKind.ADAPTIVE_SMITH, delay_model: str = DelayModel.DFR,
              setpoint=None, values: dict | None = None, progress=None) -> list[FaultPoint]:
    """Run the sweep; one :class:`FaultPoint` per axis value, in order."""
    from wncs.sim import scenarios
    from wncs.sim.emulator import SimConfig, simulate

    prof = [list(p) for p in (setpoint or scenarios.THESIS_PROFILE)]
    ts = float(design["ts"])

    def one(net: str, seed: int):
        res = simulate(SimConfig(design, board=board, controller=controller, delay_model=delay_model, network=net,
                                 duration=duration, seed=seed, setpoint=prof))
        m = scenarios.evaluate(res, design, prof)
        c = res.counters
        return m.iae_ratio, m.iae, c["motor_stops"], c["applied_corrupt"] + c["applied_stale"], c["stopped_samples"] * ts

    clean = {s: one(base, s) for s in seeds}
    out = []
    for axis in axes:
        for v in (values or {}).get(axis, AXES[axis][0]):
            net = axis_spec(base, axis, float(v))
            rows = [clean[s] if net == base else one(net, s) for s in seeds]
            a = np.array(rows, dtype=float)
            vs_clean = float(np.mean([r[1] / clean[s][1] for r, s in zip(rows, seeds)]))
            out.append(FaultPoint(axis, float(v), net, float(a[:, 0].mean()), vs_clean, float(a[:, 2].mean()),
                                  float(a[:, 3].mean()), float(a[:, 4].mean()), len(seeds)))
            if progress is not None:
                progress(out[-1])
    return out


def format_table(points: list[FaultPoint]) -> str:
    """A fixed-width text table."""
    head = ("axis", "value", "IAE ratio", "IAE/clean", "motor stops", "wrong act.", "stopped s", "network")
    rows = [(p.axis, f"{p.value:g}", f"{p.iae_ratio:.3f}", f"{p.iae_vs_clean:.3f}", f"{p.motor_stops:.1f}",
             f"{p.wrong:.1f}", f"{p.stopped_s:.2f}", p.network) for p in points]
    w = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    return "\n".join("  ".join(c.ljust(w[i]) for i, c in enumerate(r)).rstrip() for r in [head, *rows])


#: The motor's own faults (wncs.sim.sensorfault kinds) of ``wncs faults --axes sensor``, and when they start
#: (s, on the thesis-like profile: steady at 100 rps, steady at 150, decelerating to 60, at the step to 120).
SENSOR_KINDS = ("cut", "stuck-high", "stuck-low", "stall", "emi")
SENSOR_STARTS = (3.0, 7.0, 9.5, 12.0)


@dataclass
class SensorPoint:
    """One motor fault over its start times and seeds: how long the interlock took to stop the motor."""

    kind: str
    worst_stop_s: float
    mean_stop_s: float
    fault: str
    runs: int
    network: str

    def to_dict(self) -> dict:
        return asdict(self)


def run_sensor_sweep(design: dict, kinds=SENSOR_KINDS, base: str = NetworkPreset.P2P, seeds=(0, 1),
                     duration: float = 16.0, board: str = "due", controller: str = ControllerKind.ADAPTIVE_SMITH,
                     delay_model: str = DelayModel.DFR, setpoint=None, starts=SENSOR_STARTS,
                     progress=None) -> list[SensorPoint]:
    """Each motor fault at each start time and seed; one :class:`SensorPoint` per kind, in order.

    ``emi`` injects noise edges at 10 x the encoder's edge rate at the model's top speed (what a
    motor's brush noise on an unshielded encoder line looks like), which the boards' glitch filter
    passes at its limit: far above the overspeed threshold.
    """
    from wncs.design.guard import guard_of_design
    from wncs.sim import scenarios
    from wncs.sim.emulator import SimConfig, simulate

    prof = [list(p) for p in (setpoint or scenarios.THESIS_PROFILE)]
    g = guard_of_design(design)
    rate = 10.0 * g.top_rps * int(design["sensor"]["slots"])
    out = []
    for kind in kinds:
        if kind not in SENSOR_KINDS:
            raise WncsError(f"unknown motor fault {kind!r}; choose one of {', '.join(SENSOR_KINDS)}")
        stops, codes = [], set()
        for t0 in starts:
            spec = f"{kind}@{t0:g}" + (f":{rate:.0f}" if kind == "emi" else "")
            for seed in seeds:
                res = simulate(SimConfig(design, board=board, controller=controller, delay_model=delay_model,
                                         network=base, duration=duration, seed=seed, setpoint=prof, motor_fault=spec))
                stops.append(res.meta["motor_fault"]["stop_s"])
                codes.add(res.counters["fault"])
        out.append(SensorPoint(kind, float(max(stops)), float(np.mean(stops)), "/".join(sorted(codes)), len(stops),
                               base))
        if progress is not None:
            progress(out[-1])
    return out


def format_sensor_table(points: list[SensorPoint]) -> str:
    """A fixed-width text table of :func:`run_sensor_sweep`."""
    head = ("motor fault", "latched", "PWM 0 after (worst)", "(mean)", "runs", "network")
    rows = [(p.kind, p.fault, f"{p.worst_stop_s * 1000:.0f} ms", f"{p.mean_stop_s * 1000:.0f} ms", str(p.runs),
             p.network) for p in points]
    w = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    return "\n".join("  ".join(c.ljust(w[i]) for i, c in enumerate(r)).rstrip() for r in [head, *rows])
