"""The host emulator: generated node sources compiled for the host, in closed loop (wncs.sim.emulator).

Every run compiles the *generated* plant/controller/wired sources with the host board layer
(firmware/host) into a cache under a session temp folder, and checks the C node against the
float reference (wncs.sim.smith.ReferenceController) run on exactly the same frames and times.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from wncs.design.config import load_config
from wncs.design.pipeline import build_design, thesis_design
from wncs.sim.emulator import Node, SimConfig, build_node, generate_sources, host_compiler_available, simulate
from wncs.errors import WncsError

pytestmark = pytest.mark.skipif(not host_compiler_available(), reason="needs the host gcc/g++")

RPS_PER_COUNT = 2.5  # encoder resolution at 20 slots, 20 ms (docs/formats.md)


@pytest.fixture(scope="module")
def design():
    return thesis_design()


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory):
    return str(tmp_path_factory.mktemp("wncs-build"))


def _sim(design, build_dir, **kw):
    kw.setdefault("reference", True)
    return simulate(SimConfig(design, build_dir=build_dir, **kw))


def test_build_is_cached_and_nodes_are_independent(design, build_dir):
    src = generate_sources(design, "due", "controller", "pi", build_dir=build_dir)
    so = build_node(src, build_dir)
    mtime = so.stat().st_mtime_ns
    assert build_node(src, build_dir) == so and so.stat().st_mtime_ns == mtime
    a, b = Node(so), Node(so)
    try:
        a.setup(0)
        b.setup(0)
        for t in range(5):
            a.step(t)
        assert (a.loops, b.loops) == (5, 0)        # separate globals
        assert a.pop(0).startswith(b"#wncs-log v2 role=controller")
    finally:
        a.close()
        b.close()


def test_build_rejects_a_non_project(tmp_path, build_dir):
    with pytest.raises(WncsError, match="gen-firmware"):
        build_node(tmp_path, build_dir)


def test_build_takes_the_board_from_the_manifest(design, tmp_path, build_dir):
    """No manifest, no build (the headers are not parsed); the manifest's PWM full scale reaches the node."""
    src = generate_sources(design, "uno", "plant", build_dir=build_dir)
    proj = tmp_path / "proj"
    shutil.copytree(src, proj)
    (proj / "wncs-project.json").unlink()
    with pytest.raises(WncsError, match="wncs-project.json not found.*regenerate"):
        build_node(proj, build_dir)
    node = Node(build_node(src, build_dir))
    try:
        assert (node.pwm_max, node.word_bits) == (255, 16)
    finally:
        node.close()


@pytest.mark.parametrize("board", ["due", "uno"])
def test_closed_loop_c_matches_float_reference(design, build_dir, board):
    """5 s adaptive Smith loop over the p2p link: C duty = float reference duty within 1 model count.

    Due (32-bit words): every duty agrees exactly in board counts (the fixed-point errors, ~1e-5
    rps, never cross a rounding boundary here). Uno (16-bit, signals Q10.5 = 0.031 rps): the
    16-bit predictor's feedback differs from the float one by a few LSB, so the rounded duty
    differs by 1 count where the float PI output lies within kp x that difference of a rounding
    boundary (a quantisation event); the test checks that every difference is such an event.
    """
    r = _sim(design, build_dir, board=board, controller="adaptive-smith", network="p2p", duration=5.0)
    assert len(r.t) >= 240
    assert np.max(np.abs(r.duty - r.duty_ref)) <= 1.0
    assert np.array_equal(r.rtt_est, r.rtt_ref)    # the RTT estimator is integer ms on both sides
    assert np.all((r.duty >= 0) & (r.duty <= 255))
    diff = np.flatnonzero(r.duty_board != r.duty_ref_board)
    if board == "due":
        assert diff.size == 0
        assert np.max(np.abs(r.fb - r.fb_ref)) < 0.01   # log resolution 0.01 rps
    else:
        kp_board = design["controller"]["kp"]
        dfb = np.abs(r.fb - r.fb_ref)
        to_tie = np.abs(np.abs(r.u_ref - np.floor(r.u_ref)) - 0.5)
        # 0.005: the log's crps rounding of fb; 0.01 count: the 16-bit integral's own rounding
        assert np.all(to_tie[diff] <= kp_board * (dfb.max() + 0.005) + 0.01)
        # how often the loop sits near a tie depends on the trajectory: 10-32 % of the samples over
        # seeds 0..5 (measured with both the 7- and the 8-byte control frame); 40 % bounds that
        assert diff.size < 0.4 * len(r.t)
    # the loop tracks: mean measured speed over 3..4 s (before the profile's step at 4 s) within one
    # encoder count of the 100 rps setpoint
    win = (r.t > 3.0) & (r.t < 4.0)
    assert np.all(r.r[win] == 100.0)
    assert abs(np.mean(r.y[win]) - 100.0) <= RPS_PER_COUNT


def test_uno_pi_differs_only_at_rounding_ties(design, build_dir):
    """Without predictor the 16-bit PI agrees with the float one up to ties: |u - (n + 1/2)| < 0.01."""
    r = _sim(design, build_dir, board="uno", controller="pi", network="p2p", duration=5.0)
    diff = np.flatnonzero(r.duty_board != r.duty_ref_board)
    to_tie = np.abs(np.abs(r.u_ref - np.floor(r.u_ref)) - 0.5)
    assert np.all(to_tie[diff] < 0.01)
    assert np.max(np.abs(r.duty - r.duty_ref)) <= 1.0


def test_wired_loop_tracks_a_step(design, build_dir):
    """Wired PI (thesis fig. 2.17): after 2 s the mean speed is within one encoder count of the setpoint."""
    r = _sim(design, build_dir, board="due", controller="wired", duration=5.0, setpoint=[[0.0, 100.0]])
    late = r.t > 2.0
    assert abs(np.mean(r.y[late]) - 100.0) <= RPS_PER_COUNT
    assert abs(np.mean(r.speed_true[late]) - 100.0) <= RPS_PER_COUNT
    assert np.array_equal(r.duty_board, r.duty_ref_board)


def test_rtt_estimate_converges_to_fixed_delay(design, build_dir):
    """fixed:0.3 (round trip 300 ms + the UART serialisation of both frames, 3.1 ms at 57600 baud): the C estimate
    locks on within 2 ms.

    The first measurable control frame answers the first sensor frame without STOPPED (the
    controller restarts, forgetting send stamps, while the plant reports STOPPED): that frame is
    sent after the first control is applied (0.02 + 0.30 s), answered at +0.15 s and measured one
    round trip later, at about 0.8 s.
    """
    from wncs.firmware.protocol import PROTOCOL

    r = _sim(design, build_dir, controller="adaptive-smith", network="fixed:0.3", duration=3.0, reference=False)
    ser = (PROTOCOL.message("sensor").frame_len + PROTOCOL.message("control").frame_len) * 10 / design["link"]["baud"]
    rtt = 0.3 + ser
    locked = np.flatnonzero(np.abs(r.rtt_est - rtt) <= 0.002)
    assert locked.size and r.t[locked[0]] < 0.9
    after = r.t >= r.t[locked[0]]
    assert np.all(np.abs(r.rtt_est[after] - rtt) <= 0.002)
    assert np.all(np.abs(r.rtt_est[after] - r.rtt_true[after]) <= 0.002)  # ms truncation of millis()


def test_outage_stops_the_motor_and_recovers(design, build_dir):
    """A 1 s link outage from t = 2 s: the plant's failsafe stops the motor, the loop recovers after it."""
    r = _sim(design, build_dir, controller="adaptive-smith", network="fixed:0.08+blackout=2:1:drop",
             duration=6.0, seed=2, setpoint=[[0.0, 100.0]])
    (a, b), = r.meta["outages"]
    assert (a, b) == (2.0, 3.0)
    # last control frame arrives <= a + 0.08 s; the plant stops after missed_frames_stop + 1 ticks
    stop_by = a + 0.08 + (design["link"]["missed_frames_stop"] + 2) * design["ts"]
    during = (r.trace_t >= stop_by) & (r.trace_t <= b)
    assert during.sum() >= 10 and np.all(r.trace_duty[during] == 0.0)
    after = (r.trace_t > b + 0.3) & (r.trace_t < b + 1.0)
    assert np.all(r.trace_duty[after] > 0.0)
    assert r.counters["stopped_samples"] >= int((b - stop_by) / design["ts"])
    end = r.t > 5.0
    assert abs(np.mean(r.y[end]) - 100.0) <= RPS_PER_COUNT
    assert np.max(np.abs(r.duty - r.duty_ref)) <= 1.0   # the reference mirrors the restart too


def test_bit_errors_are_counted_and_never_reach_the_pwm(design, build_dir):
    """p2p + BER 1e-3: corrupted frames are rejected (counted), every duty stays in 0..255."""
    r = _sim(design, build_dir, controller="adaptive-smith", network="p2p+ber=1e-3", duration=5.0, seed=1)
    assert r.counters["bits_flipped"] > 0
    assert r.counters["parser_errors"] > 0
    assert r.counters["controller_link"]["bad_crc"] + r.counters["plant_link"]["bad_crc"] > 0
    assert np.all((r.duty >= 0) & (r.duty <= 255)) and np.all((r.trace_duty >= 0) & (r.trace_duty <= 255))
    assert np.max(np.abs(r.duty - r.duty_ref)) <= 1.0


def test_bad_config(design, build_dir):
    with pytest.raises(WncsError, match="controller"):
        simulate(SimConfig(design, controller="lqr", build_dir=build_dir))
    with pytest.raises(WncsError, match="board"):
        simulate(SimConfig(design, board="mega", build_dir=build_dir))
    with pytest.raises(WncsError, match="duration"):
        simulate(SimConfig(design, duration=-1, build_dir=build_dir))


def test_dead_time_motor_is_the_motor_shifted_in_time():
    """The plant's identified dead time in the emulated motor: the speed is the undelayed motor's, theta later."""
    from wncs.sim.motor import DeadTimeMotor, Motor

    ref = Motor([4.159], [1.0, 3.888])
    dm = DeadTimeMotor(Motor([4.159], [1.0, 3.888]), 0.03)
    duties = [100.0, 200.0, 50.0]
    ref_speed, del_speed = [], []
    for k in range(300):                          # 1 ms events, duty changes every 100 ms
        if k % 100 == 0:
            dm.set_duty(duties[k // 100])
        if k >= 30 and (k - 30) % 100 == 0:
            ref.set_duty(duties[(k - 30) // 100])
        ref.advance(0.001)
        dm.advance(0.001)
        ref_speed.append(ref.speed)
        del_speed.append(dm.speed)
    assert max(map(abs, del_speed[:30])) < 1e-9 and del_speed[60] > 5.0   # nothing for 30 ms, then it moves
    # the same exact ZOH propagation, split at the change times: equal to round-off
    assert np.max(np.abs(np.array(del_speed) - np.array(ref_speed))) < 1e-9


def test_a_plant_with_dead_time_closes_through_the_generated_predictor(tmp_path):
    """The real motor with 30 ms of dead time: its tuned design, the generated adaptive Smith predictor
    (whose model carries the dead time) and the emulated motor (which has it) track the design's own
    setpoints within 10 % of the eq. 4.16 limit, which is computed with the dead time (measured 1.055;
    a predictor model without the dead time gives 1.52, a motor without it beats the limit, 0.85)."""
    from wncs.sim import scenarios

    cfg = load_config()
    cfg["sensor"]["slots"] = 315
    plant = {"num": [0.2009], "den": [1.0, 4.332], "input_delay": 0.03, "units": {"input": "pwm", "output": "rps"}}
    d = build_design(cfg, plant, "real motor + 30 ms")
    assert len(d["plant_discrete"]["den"]) == 5                 # first order + the mean speed + 1.5 samples
    res = simulate(SimConfig(design=d, controller="adaptive-smith", delay_model="dfr", network="p2p",
                             duration=8.0, setpoint=d["setpoint"]["profile"], build_dir=tmp_path))
    m = scenarios.evaluate(res, d, d["setpoint"]["profile"])
    assert 0.95 < m.iae_ratio < 1.1
    assert m.steady_state_error < 0.02
