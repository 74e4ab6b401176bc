"""Numeric golden outputs of the generated difference equations and controller steps.

For every controller variant of the golden projects (tests/golden, both word sizes), the
generated ``wncs_design.h`` and the runtime are compiled with the host gcc into
tests/c/design_driver.c and fed a fixed input sequence (setpoint steps, a measured speed that
lags it with encoder quantisation, and for the adaptive predictor a wandering RTT estimate).
The outputs are

1. committed (tests/golden/numeric/<variant>.out.golden) and compared exactly, so any change to
   the generated C's behaviour shows in a diff (regenerate: WNCS_REGEN_GOLDEN=1);
2. compared with the float Python reference (wncs.design.pi.PIController and wncs.sim.smith), which is fed
   the same inputs and, for the predictor's model, the duties the C actually sent (shadow mode):
   the duty must be within 1 PWM count of the design's 8-bit unit.
"""

from __future__ import annotations

import math
import os
import subprocess

import pytest

from conftest import ROOT
import goldens as golden
from wncs.firmware.fixeddesign import fixed_design
from wncs.firmware.request import resolve_options
from wncs.registry import MODEL_FULL_SCALE
from wncs.fileio import atomic_write_text
from wncs.design.pi import PIController, PIGains

REGEN = os.environ.get("WNCS_REGEN_GOLDEN") == "1"
NUMERIC = golden.GOLDEN_DIR / "numeric"
CONTROLLER_VARIANTS = sorted(n for n in golden.VARIANTS if "-controller-" in n)
N = 600


def _inputs():
    """Fixed inputs in engineering units: (r rps, y rps, tau ms) per sample (pure arithmetic: reproducible)."""
    seq, y, state = [], 0.0, 12345
    for k in range(N):
        r = (100.0, 150.0, 60.0, 120.0)[k // 150]
        y += (r - y) * (1 - math.exp(-0.02 / 0.25))
        state = (1103515245 * state + 12345) % 2**31
        noise = (state / 2**31 - 0.5) * 5.0
        ym = 2.5 * round((y + noise) / 2.5)  # encoder quantisation: 2.5 rps per count
        tau = int(round(280 + 120 * math.sin(2 * math.pi * k / 400)))  # 160..400 ms, the relay network
        seq.append((r, max(ym, 0.0), tau))
    return seq


@pytest.fixture(scope="module")
def design():
    return golden.thesis_design()


def _build(tmp_path, name, files):
    proj = tmp_path / name
    for rel, text in files.items():
        p = proj / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    word = 16 if name.startswith("uno") else 32
    exe = proj / "driver"
    cmd = ["gcc", "-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", f"-DWNCS_WORD_BITS={word}",
           "-I", str(proj / "include"), "-I", str(proj / "lib" / "wncs"),
           str(ROOT / "tests" / "c" / "design_driver.c"), *map(str, sorted((proj / "lib" / "wncs").glob("*.c"))), "-o", str(exe)]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return exe


def _run(exe, fx, seq):
    f = fx.sig_q.frac_bits
    text = "".join(f"{round(r * 2**f)} {round(y * 2**f)} {tau}\n" for r, y, tau in seq)
    out = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True).stdout
    return out


@pytest.mark.parametrize("name", CONTROLLER_VARIANTS)
def test_numeric_golden_and_float_reference(name, design, tmp_path):
    files = golden.render_variant(name, design)
    res = resolve_options(design, golden.VARIANTS[name])
    fx = fixed_design(design, res)
    seq = _inputs()
    out = _run(_build(tmp_path, name, files), fx, seq)

    # 1. exact golden comparison
    path = NUMERIC / f"{name}.out.golden"
    if REGEN:
        atomic_write_text(path, out)
    assert path.is_file(), f"no numeric golden for {name}: run WNCS_REGEN_GOLDEN=1 pytest {__file__}"
    assert out == path.read_text(), f"{name}: generated C behaviour changed; regenerate numeric goldens if intended"

    # 2. float reference, shadowing the C's sent duties
    lines = out.splitlines()
    assert lines[-1].startswith("sat ")
    rows = [tuple(int(v) for v in line.split()) for line in lines[:-1]]
    assert len(rows) == N
    sf = 2.0 ** fx.sig_q.frac_bits
    s = fx.scale
    c = design["controller"]
    pi = PIController(PIGains(c["kp"] * s, c["ki"] * s, design["ts"]), c["u_min"] * s, c["u_max"] * s,
                      anti_windup=c["anti_windup"], integral_threshold=c["integral_threshold"] * s,
                      backcalc_gain=c["backcalc_gain"])
    smith = None
    if res.controller != "pi":
        from wncs.design.discretize import DiscreteTF
        from wncs.sim.smith import SmithPredictor

        pd = design["plant_discrete"]
        model = DiscreteTF([b / s for b in pd["num"]], pd["den"], design["ts"])
        smith = SmithPredictor(model, kind=res.delay_model, tau=fx.values["tau_ms"] / 1000.0)
    worst = worst_fb = 0.0
    for (r, y, tau), (fb_c, duty_c, _yh, _yd) in zip(seq, rows):
        fb = y
        if smith is not None:
            if res.controller == "adaptive-smith":
                smith.set_tau(tau / 1000.0)
            fb = smith.feedback(y)
            worst_fb = max(worst_fb, abs(fb - fb_c / sf))
        _, duty_ref = pi.step(r, fb_c / sf if smith is not None else fb)
        worst = max(worst, abs(duty_c - duty_ref) / s)  # in the design's 8-bit counts
        if smith is not None:
            smith.sent(duty_c)  # shadow: the model sees what the C sent
    # the PI is fed the C's feedback so that the duty comparison isolates the PI arithmetic;
    # the feedback itself is checked against the float predictor separately (below)
    assert worst <= 1.0, f"{name}: duty differs from the float reference by {worst:.3f} counts of {MODEL_FULL_SCALE}"
    if smith is not None:
        # predictor feedback: rps; bounds from wncs.firmware.fixedpoint's worst-case analysis (test_runtime_c.py),
        # plus the adaptive case's coefficient switching: measured worst 0.21 rps on 16-bit words and 3.7e-6 rps
        # on 32-bit words; the tolerances (0.5 rps = 0.2 encoder counts, 1e-4) leave ~2.4x and ~4x room
        tol = 0.5 if name.startswith("uno") else 1e-4
        assert worst_fb <= tol, f"{name}: Smith feedback differs from the float reference by {worst_fb:.4g} rps"
