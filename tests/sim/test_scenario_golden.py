"""Numeric golden output of a short closed-loop scenario of the generated C (host emulator).

Three seconds of the adaptive Smith predictor (DFR) on the relay network, seed 0, for the Due's
and the Uno's generated sources: per controller sample the time (ms), the plant's sample counter,
the measured speed (encoder counts x 100 / 2.5 -> centi-rps), the duty (board counts) and the RTT
estimate (ms), all integers the C produced. Committed under tests/golden/numeric/; any change to
the generated C's behaviour (or to the emulator's timing) shows here as a diff. Regenerate after
an intended change with WNCS_REGEN_GOLDEN=1.
"""

import os

import numpy as np
import pytest

import goldens as golden
from wncs.sim.emulator import SimConfig, host_compiler_available, simulate
from wncs.fileio import atomic_write_text

REGEN = os.environ.get("WNCS_REGEN_GOLDEN") == "1"


@pytest.mark.skipif(not host_compiler_available(), reason="no host C compiler")
@pytest.mark.parametrize("board", ["due", "uno"])
def test_short_scenario_golden(board, tmp_path):
    res = simulate(SimConfig(design=golden.thesis_design(), board=board, controller="adaptive-smith",
                             delay_model="dfr", network="relay", duration=3.0, seed=0, reference=False,
                             build_dir=tmp_path))
    rows = ["t_ms,sample,speed_crps,duty_board,rtt_est_ms"]
    for t, k, y, d, rtt in zip(res.t, res.sample, res.y, res.duty_board, res.rtt_est):
        rows.append(f"{int(round(t * 1000))},{int(k)},{int(round(y * 100))},{int(d)},{int(round(rtt * 1000))}")
    text = "\n".join(rows) + "\n"
    path = golden.GOLDEN_DIR / "numeric" / f"scenario-{board}-adaptive-dfr-relay.csv.golden"
    if REGEN:
        atomic_write_text(path, text)
    assert path.is_file(), "no scenario golden: run WNCS_REGEN_GOLDEN=1 pytest tests/sim/test_scenario_golden.py"
    want = path.read_text()
    assert len(rows) > 100  # ~150 samples in 3 s at 20 ms
    assert text == want, f"the generated C's closed-loop behaviour changed ({board}); regenerate if intended"
    duty = np.array([int(r.split(",")[3]) for r in rows[1:]])
    assert duty.min() >= 0 and duty.max() <= (4095 if board == "due" else 255)
