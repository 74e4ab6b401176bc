"""The node steps of the C runtime (firmware/wncs_node.c), called directly.

Each generated project of the thesis design (tests/goldens.py variants) is compiled with the host gcc
together with tests/c/node_harness.c, at the word size of its board (-DWNCS_WORD_BITS=16 for the
Uno, the ATmega328P's arithmetic; 32 for the Due), into a shared library driven through ctypes.
Covered: the controller's restart rules, link watchdog and lost-frame catch-up, the plant's tick and
watchdog, the wired step, the setpoint profile (division-free, against the ``%`` formula it
replaces), the serial setpoint parser with garbage, and the float reference controller
(wncs.sim.smith.ReferenceController) run on the same frames as the C node.
"""

from __future__ import annotations

import ctypes
import random
import subprocess
import zlib

import pytest

from conftest import ROOT
import goldens as golden
from wncs.firmware import protocol
from wncs.firmware.boards import load_board
from wncs.design.pipeline import pot_full_rps
from wncs.firmware.codegen import MODEL_FULL_SCALE
from wncs.registry import LOST_FRAMES_MAX as CATCHUP_MAX
from wncs.sim.smith import ReferenceController, Setpoint

CFLAGS = ["-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", "-pedantic", "-shared", "-fPIC"]
STOPPED = protocol.PROTOCOL.bit("sensor", "status", "stopped")
BOOT = protocol.PROTOCOL.bit("sensor", "status", "boot")
LINK_ERRORS = protocol.PROTOCOL.bit("sensor", "status", "link_errors")
CLAMPED = protocol.PROTOCOL.bit("sensor", "status", "duty_clamped")
ENC_OVERFLOW = protocol.PROTOCOL.bit("sensor", "status", "enc_overflow")

I64 = ctypes.c_int64


class NodeLib:
    """ctypes view of tests/c/node_harness.c built for one generated project."""

    def __init__(self, path, word_bits):
        self.dll = d = ctypes.CDLL(str(path))
        self.word_bits = word_bits
        u32, ci, p = ctypes.c_uint32, ctypes.c_int, ctypes.c_void_p
        for name in ("h_speed", "h_duty_q12", "h_crps", "h_sp_at", "h_probe_feedback"):
            getattr(d, name).restype = I64
        d.h_speed.argtypes = [ctypes.c_uint16]
        d.h_duty_q12.argtypes = [ctypes.c_int16]
        d.h_crps.argtypes = [I64]
        d.h_urem32.argtypes, d.h_urem32.restype = [u32, u32], u32
        d.h_sp_config.argtypes = [ci, p, p, ci, I64]
        d.h_sp_init.argtypes = [u32]
        d.h_sp_at.argtypes = [u32]
        d.h_sp_serial.argtypes = [ci]
        d.h_sp_pot.argtypes = [ctypes.c_uint16]
        d.h_ctrl_init.argtypes = [u32]
        d.h_ctrl_sensor.argtypes = [ci, ci, ci, ci, ci, u32, p]
        d.h_ctrl_rx.argtypes = [ctypes.c_char_p, ci, u32, p, ci]
        d.h_ctrl_loop.argtypes = [u32]
        d.h_probe_feedback.argtypes = [I64]
        d.h_probe_sent.argtypes = [ci]
        d.h_probe_set_tau.argtypes = [ci]
        d.h_plant_rx.argtypes = [ctypes.c_char_p, ci, u32]
        d.h_plant_tick.argtypes = [ci, u32, p]
        d.h_wired_init.argtypes = [u32]
        d.h_wired_tick.argtypes = [ci, u32, p]
        assert d.h_word_bits() == word_bits
        self.sig_frac = d.h_sig_frac()
        self.ts_ms = d.h_ts_ms()
        self.missed = d.h_missed_frames_stop()

    def sensor(self, sample, counts, echo=0, hold=0, status=0, now=0):
        out = (I64 * 10)()
        self.dll.h_ctrl_sensor(sample, counts, echo, hold, status, now, out)
        keys = ("duty", "tau_ms", "r", "y", "y_fb", "restarted", "sample", "frame_len", "seq", "q12")
        return dict(zip(keys, out[:]))

    def ctrl_rx(self, data: bytes, now):
        out = (I64 * 640)()
        n = self.dll.h_ctrl_rx(data, len(data), now, out, 64)
        return [list(out[10 * i:10 * i + 10]) for i in range(min(n, 64))]

    def ctrl_state(self):
        out = (I64 * 10)()
        self.dll.h_ctrl_state(out)
        keys = ("link_up", "plant_stopped", "have_sample", "last_sample", "seq", "integ", "yhat", "u_prev",
                "frames", "stale")
        return dict(zip(keys, out[:]))

    def plant_tick(self, counts, now):
        out = (I64 * 9)()
        self.dll.h_plant_tick(counts, now, out)
        keys = ("sample", "counts", "echo", "hold_ms", "status", "pwm_write", "duty_q12", "frame_len", "decodes")
        return dict(zip(keys, out[:]))

    def plant_rx(self, data: bytes, now):
        return self.dll.h_plant_rx(data, len(data), now)

    def plant_frame(self):
        buf = ctypes.create_string_buffer(32)
        n = self.dll.h_plant_frame(buf)
        return buf.raw[:n]

    def plant_state(self):
        out = (I64 * 8)()
        self.dll.h_plant_state(out)
        keys = ("duty_q12", "missed", "stopped", "controlled", "booting", "clamped", "under_control", "pwm_counts")
        return dict(zip(keys, out[:]))

    def wired_tick(self, counts, now):
        out = (I64 * 5)()
        self.dll.h_wired_tick(counts, now, out)
        return dict(zip(("sample", "r", "y", "duty", "duty_q12"), out[:]))

    def sp_config(self, source, ms, sig, full):
        ms_a = (ctypes.c_uint32 * len(ms))(*ms)
        sig_a = (I64 * len(sig))(*sig)
        assert self.dll.h_sp_config(source, ms_a, sig_a, len(ms), full) == 0


SOURCES = {"profile": 0, "pot": 1, "serial": 2}


@pytest.fixture(scope="module")
def design():
    return golden.thesis_design()


@pytest.fixture(scope="module")
def build(design, tmp_path_factory):
    """name -> NodeLib, built once per module."""
    cache = {}

    def get(name):
        if name not in cache:
            files = golden.render_variant(name, design)
            proj = tmp_path_factory.mktemp(name)
            for rel, text in files.items():
                p = proj / rel
                p.parent.mkdir(parents=True, exist_ok=True)
                p.write_text(text)
            word = 16 if name.startswith("uno") else 32
            so = proj / "node.so"
            cmd = ["gcc", *CFLAGS, f"-DWNCS_WORD_BITS={word}", "-I", str(proj / "include"), "-I", str(proj / "lib" / "wncs"),
                   str(ROOT / "tests" / "c" / "node_harness.c"), *map(str, sorted((proj / "lib" / "wncs").glob("*.c"))),
                   "-o", str(so)]
            res = subprocess.run(cmd, capture_output=True, text=True)
            assert res.returncode == 0, res.stderr
            cache[name] = NodeLib(so, word)
        return cache[name]

    return get


BOARDS = ["uno", "due"]


def _rps(lib, v):
    return v / 2.0 ** lib.sig_frac


# ============================================================================ setpoint
def _old_setpoint(ms, sig):
    """The profile code that lived in templates/roles/_common.j2, transcribed literally (uint32 % period)."""
    period = (ms[-1] + (ms[-1] - (ms[-2] if len(ms) > 1 else 0)) + 1) & 0xFFFFFFFF
    state = {"i": 0}

    def at(now, t0):
        t = ((now - t0) & 0xFFFFFFFF) % period
        i = state["i"]
        if t < ms[i]:
            i = 0
        while i + 1 < len(ms) and t >= ms[i + 1]:
            i += 1
        state["i"] = i
        return sig[i] if t >= ms[i] else 0

    return at


@pytest.mark.parametrize("board", BOARDS)
def test_setpoint_profile_equals_the_modulo_formula(build, board):
    """Division-free profile == (now - t0) % period of the old code, for every call, over random profiles and times:
    small steps (every frame), gaps of several periods (outages), times going backwards, and the 2^32 ms wrap."""
    lib = build(f"{board}-controller-pi")
    rng = random.Random(7)
    for trial in range(40):
        n = rng.randint(1, 6)
        ms = sorted(rng.sample(range(0, 5000), n))
        if trial % 3 == 0:
            ms[0] = 0
        sig = [rng.randint(-1000, 1000) for _ in range(n)]
        lib.sp_config(SOURCES["profile"], ms, sig, 0)
        t0 = rng.choice([0, 3, rng.randrange(2**32)])
        lib.dll.h_sp_init(t0)
        old = _old_setpoint(ms, sig)
        now = t0
        for _ in range(600):
            kind = rng.random()
            if kind < 0.85:
                now += rng.choice([0, 1, 20, 20, 20, 21])         # frames, 1 ms resolution
            elif kind < 0.95:
                now += rng.randrange(0, 200_000)                   # an outage: many periods
            elif kind < 0.98:
                now -= rng.randrange(0, 3000)                      # backwards (not millis(), but defined)
            else:
                now += rng.randrange(0, 2**32)                     # anywhere, across the wrap
            now &= 0xFFFFFFFF
            assert lib.dll.h_sp_at(now) == old(now, t0), (ms, sig, t0, now)


def test_urem32_is_the_remainder(build):
    lib = build("uno-controller-pi")
    rng = random.Random(3)
    edge = [0, 1, 2, 3, 20, 2**31 - 1, 2**31, 2**31 + 1, 2**32 - 2, 2**32 - 1]
    pairs = [(x, p) for x in edge for p in edge if p] + [(rng.randrange(2**32), rng.randrange(1, 2**rng.randint(1, 32)))
                                                        for _ in range(20000)]
    for x, p in pairs:
        assert lib.dll.h_urem32(x, p) == x % p, (x, p)


@pytest.mark.parametrize("board", BOARDS)
def test_setpoint_python_mirror_matches_c(build, design, board):
    """Setpoint (the reference's) gives the C's value (in rps) on the design's profile, over the repetitions."""
    lib = build(f"{board}-controller-pi")
    lib.dll.h_ctrl_init(0)
    prof = design["setpoint"]["profile"]
    ms = [int(round(t * 1000)) for t, _ in prof]
    lib.sp_config(SOURCES["profile"], ms, [round(r * 2**lib.sig_frac) for _, r in prof], 0)
    lib.dll.h_sp_init(0)
    sp = Setpoint(ms, [r for _, r in prof], 0)
    for now in range(0, 4 * sp.period_ms, 7):
        assert _rps(lib, lib.dll.h_sp_at(now)) == pytest.approx(sp.at(now), abs=2.0**-lib.sig_frac)


@pytest.mark.parametrize("board", BOARDS)
def test_serial_setpoint_parser_survives_garbage(build, design, board):
    """'S<rps>\\n' sets the setpoint (whole rps, clamped to 200); anything else abandons the command; random
    garbage never yields a value outside 0..200 rps, and the C equals the Python mirror byte for byte."""
    lib = build(f"{board}-wired")
    POT_FULL_RPS = pot_full_rps(design)
    assert POT_FULL_RPS == 200.0  # the thesis design's 0..200 rps (3.10)
    full = round(POT_FULL_RPS * 2**lib.sig_frac)
    lib.sp_config(SOURCES["serial"], [0], [0], full)
    lib.dll.h_sp_init(0)

    def feed(text):
        for ch in text.encode("latin-1"):
            lib.dll.h_sp_serial(ch)
        return _rps(lib, lib.dll.h_sp_at(0))

    assert feed("") == 0.0
    assert feed("S120\n") == 120.0
    assert feed("S999\r") == 200.0            # clamped to the potentiometer's full scale
    assert feed("S12x3\n") == 200.0           # broken command: ignored, previous setpoint kept
    assert feed("S1234567\n") == 200.0        # more than 6 digits: abandoned
    assert feed("\n50\n") == 200.0            # digits without S: ignored
    assert feed("SS50\n") == 50.0             # a new S restarts the command
    assert feed("S\n") == 0.0                 # "S" alone: 0 rps
    assert feed("S-5\n") == 0.0               # no sign: ignored
    assert feed("S000180\r\n") == 180.0       # leading zeros; the LF after CR is an ignored stray
    # garbage, C against the mirror
    rng = random.Random(11)
    sp = Setpoint([0], [0.0], 0, source="serial", full=POT_FULL_RPS)
    for ch in "S000180\r\n".encode():
        sp.serial(ch)
    alphabet = list(b"S0123456789\r\n") + list(range(256))
    for _ in range(20000):
        ch = rng.choice(alphabet)
        lib.dll.h_sp_serial(ch)
        sp.serial(ch)
        v = _rps(lib, lib.dll.h_sp_at(0))
        assert v == sp.at(0)
        assert 0.0 <= v <= POT_FULL_RPS


@pytest.mark.parametrize("board", BOARDS)
def test_pot_setpoint_maps_0_1023_to_0_200_rps(build, design, board):
    lib = build(f"{board}-wired")
    POT_FULL_RPS = pot_full_rps(design)
    assert POT_FULL_RPS == 200.0  # the thesis design's 0..200 rps (3.10)
    full = round(POT_FULL_RPS * 2**lib.sig_frac)
    lib.sp_config(SOURCES["pot"], [0], [0], full)
    lib.dll.h_sp_init(0)
    for q in (0, 1, 511, 512, 1022, 1023):
        lib.dll.h_sp_pot(q)
        assert lib.dll.h_sp_at(0) == (q * full + 511) // 1023   # rounded, 0 and full scale exact
    assert _rps(lib, lib.dll.h_sp_at(0)) == POT_FULL_RPS


# ============================================================================ controller
def _frames_up(lib, n, now0=20, counts=20):
    """n normal frames, 20 ms apart, each echoing the previous control frame."""
    outs = []
    for k in range(n):
        outs.append(lib.sensor(k, counts, echo=k, hold=5, status=0, now=now0 + 20 * k))
        assert lib.dll.h_ctrl_loop(now0 + 20 * k) == 1
    return outs


@pytest.mark.parametrize("board", BOARDS)
def test_controller_first_frame_restarts_and_frame_carries_the_duty(build, board):
    lib = build(f"{board}-controller-adaptive-smith-dfr")
    assert lib.dll.h_ctrl_init(0) == 0
    assert lib.ctrl_state()["link_up"] == 0
    o = lib.sensor(0, 0, now=20)
    assert o["restarted"] == 1 and o["seq"] == 1 and o["frame_len"] == protocol.PROTOCOL.message("control").frame_len
    assert o["q12"] == lib.dll.h_duty_q12(o["duty"])
    assert lib.ctrl_state()["link_up"] == 1
    o2 = lib.sensor(1, 0, echo=1, hold=3, now=40)
    assert o2["restarted"] == 0 and o2["seq"] == 2
    assert o2["tau_ms"] == 40 - 20 - 3                         # eq. 4.2: t_recv - t_send - hold


@pytest.mark.parametrize("board", BOARDS)
def test_controller_restart_rules(build, board):
    """Link back or the plant just stopped -> restart from rest; the plant stays stopped -> only the PI resets;
    the plant running again -> no restart."""
    lib = build(f"{board}-controller-adaptive-smith-exact")
    lib.dll.h_ctrl_init(0)
    _frames_up(lib, 10)
    st = lib.ctrl_state()
    assert st["integ"] != 0 and st["yhat"] != 0 and st["have_sample"] == 1
    o = lib.sensor(10, 40, status=STOPPED, now=220)          # the plant's watchdog has just stopped the motor
    assert o["restarted"] == 1
    st = lib.ctrl_state()
    assert st["plant_stopped"] == 1
    # restarted from rest: the predictor's model starts again from zero (y_fb = y + yhat - yhat_d with a zero
    # history is y), the integral holds one sample's ki_ts e only
    assert o["y_fb"] == o["y"]
    o = lib.sensor(11, 40, status=STOPPED, now=240)          # stays stopped: no restart, but no wind-up
    assert o["restarted"] == 0
    st_stopped = lib.ctrl_state()
    o2 = lib.sensor(12, 40, status=STOPPED, now=260)
    assert lib.ctrl_state()["integ"] == st_stopped["integ"]  # PI reset before every step: the same one-step integral
    assert o2["restarted"] == 0
    o = lib.sensor(13, 40, status=0, now=280)                # running again
    assert o["restarted"] == 0 and lib.ctrl_state()["plant_stopped"] == 0


@pytest.mark.parametrize("board", BOARDS)
def test_controller_link_watchdog(build, board):
    """Down after more than missed_frames_stop * Ts without a frame (not at exactly that), the parser restarts
    (a rebooted plant's sample counter is accepted), and the next frame restarts the loop with no catch-up."""
    lib = build(f"{board}-controller-adaptive-smith-dfr")
    lib.dll.h_ctrl_init(0)
    sensor = lambda s, now: protocol.encode("sensor", sample=s, counts=40, echo=0, hold_ms=0, status=0)
    for k in range(20):
        assert len(lib.ctrl_rx(sensor(100 + k, 0), 20 * (k + 1))) == 1
    last = 20 * 20
    limit = lib.missed * lib.ts_ms
    assert lib.dll.h_ctrl_loop(last + limit) == 1            # exactly the limit: still up
    assert len(lib.ctrl_rx(sensor(50, 0), last + limit)) == 0  # a stale sample counter is rejected while up
    assert lib.ctrl_state()["stale"] == 1
    assert lib.dll.h_ctrl_loop(last + limit + 1) == 0          # one ms more: down
    assert lib.ctrl_state()["frames"] == 0                     # the parser restarted
    rows = lib.ctrl_rx(sensor(0, 0), last + limit + 5)         # the rebooted plant's sample 0 is accepted
    assert len(rows) == 1 and rows[0][5] == 1                  # ... and restarts the loop
    assert lib.ctrl_state()["link_up"] == 1
    # the frame stream with garbage in between: CRC and resync drop the garbage, frames still step
    rng = random.Random(5)
    data = b"".join(bytes(rng.randrange(256) for _ in range(rng.randint(0, 9))) + sensor(1 + k, 0) for k in range(30))
    rows = lib.ctrl_rx(data, last + limit + 20)
    assert 25 <= len(rows) <= 30                               # garbage may swallow a frame's sync, never add one
    assert all(0 <= r[0] <= 255 for r in rows)


@pytest.mark.parametrize("board", BOARDS)
@pytest.mark.parametrize("gap", [1, 3, 40, 200])
def test_controller_lost_frame_catch_up(build, board, gap):
    """Uplink frames lost: the predictor steps over them with the held duty (at most CATCHUP_MAX), bit for bit
    what a bare predictor fed feedback(0) that many times computes; wrapping sample counters count right."""
    lib = build(f"{board}-controller-smith-exact")
    lib.dll.h_ctrl_init(0)
    lib.dll.h_probe_reset()
    s0 = 250                                                   # the sample counter wraps inside the gap
    samples = [s0 + k for k in range(5)] + [s0 + 4 + gap]
    now = 20
    for k, s in enumerate(samples):
        y = int(lib.dll.h_speed(30 + k))
        if k == len(samples) - 1:
            lost = min(gap - 1, CATCHUP_MAX)
            for _ in range(lost):
                lib.dll.h_probe_feedback(0)
            now += 20 * gap
        fb = lib.dll.h_probe_feedback(y)
        o = lib.sensor(s & 0xFF, 30 + k, now=now)
        assert o["y_fb"] == fb, (k, s)
        lib.dll.h_probe_sent(o["duty"])
        now += 20


@pytest.mark.parametrize("board", BOARDS)
def test_controller_saturated_hold_is_no_rtt_measurement(build, board):
    lib = build(f"{board}-controller-adaptive-smith-dfr")
    lib.dll.h_ctrl_init(0)
    lib.sensor(0, 0, now=20)                                   # control frame seq 1 sent at 20
    o = lib.sensor(1, 0, echo=1, hold=255, now=40)             # saturated hold: vacant sample
    assert o["tau_ms"] == lib.ts_ms                            # 0 + Ts (vacant sampling)
    o = lib.sensor(2, 0, echo=2, hold=254, now=60)             # seq 2 sent at 40: 60 - 40 - 254 < 0: ignored
    assert o["tau_ms"] == 2 * lib.ts_ms


# ============================================================================ plant
def _control(seq, duty, answer):
    """A control frame (protocol v2: ``answer`` is the plant sample it answers)."""
    return protocol.encode("control", seq=seq, answer=answer, duty=duty)


@pytest.mark.parametrize("board", BOARDS)
def test_plant_tick_and_watchdog(build, board):
    lib = build(f"{board}-plant")
    lib.dll.h_plant_init()
    # before any control: motor off, no PWM write, BOOT flagged on the first frames
    t = lib.plant_tick(7, 20)
    assert t["decodes"] == 1 and t["sample"] == 0 and t["counts"] == 7 and t["pwm_write"] == 0 and t["duty_q12"] == 0
    assert t["status"] & BOOT and not t["status"] & STOPPED
    assert lib.plant_state()["under_control"] == 0
    # control applied on arrival
    assert lib.plant_rx(_control(1, 2048, answer=1), 25) == 0  # answers a sample not sent yet: refused
    assert lib.plant_rx(_control(2, 2048, answer=0), 25) == 1
    st = lib.plant_state()
    assert st["duty_q12"] == 2048 and st["under_control"] == 1 and st["missed"] == 0
    t = lib.plant_tick(9, 40)
    assert t["echo"] == 2 and t["hold_ms"] == 15 and t["pwm_write"] == 0
    # a duty above full scale is clamped and flagged
    assert lib.plant_rx(_control(3, 3000, answer=0), 41) == 0  # answers sample 0 again (a new seq): refused
    assert lib.plant_tick(9, 42)["status"] & LINK_ERRORS        # the refusal is a link error
    lib.plant_rx(_control(4, 5000, answer=2), 45)
    assert lib.plant_state()["duty_q12"] == 4095
    assert lib.plant_tick(9, 60)["status"] & CLAMPED
    # garbage: link_errors on the next frame only
    lib.plant_rx(b"\x55\x21\x00\x00\x00\x00", 61)
    assert lib.plant_tick(9, 80)["status"] & LINK_ERRORS
    assert not lib.plant_tick(9, 100)["status"] & LINK_ERRORS
    assert lib.plant_tick(0xFFFF, 120)["status"] & ENC_OVERFLOW
    # watchdog: missed counts samples since the last control frame (seq 4 at 45, then ticks 60..120: 4)
    missed = lib.plant_state()["missed"]
    now = 120
    stops = []
    for k in range(lib.missed + 15):
        now += 20
        t = lib.plant_tick(9, now)
        stops.append(t["pwm_write"])
        if t["pwm_write"]:
            assert t["duty_q12"] == 0 and t["status"] & STOPPED
            assert missed + k + 1 == lib.missed + 1              # stops at missed_frames_stop + 1 silent samples
    assert stops.count(1) == 1                                   # the PWM is written once
    assert lib.plant_state()["stopped"] == 1 and lib.plant_state()["under_control"] == 0
    assert t["status"] & STOPPED and t["hold_ms"] == 255         # hold saturates
    # an answer to a sample sent before the stop never restarts the motor, whatever its seq
    assert lib.plant_rx(_control(1, 1000, answer=(t["sample"] - 15 - missed) & 0xFF), now + 1) == 0
    assert lib.plant_state()["stopped"] == 1 and lib.plant_state()["duty_q12"] == 0
    # the parser window is forgotten while stopped: a rebooted controller's seq 1 answering a sample
    # sent after the stop is accepted and the motor runs again
    assert lib.plant_rx(_control(1, 1000, answer=t["sample"]), now + 1) == 1
    st = lib.plant_state()
    assert st["stopped"] == 0 and st["duty_q12"] == 1000 and st["under_control"] == 1
    assert st["pwm_counts"] == 1000 * load_board(board).pwm_max // 4095   # the log's board counts


@pytest.mark.parametrize("board", BOARDS)
def test_plant_survives_garbage(build, board):
    """Random bytes and corrupted frames never reach the PWM; only valid fresh control frames do."""
    lib = build(f"{board}-plant")
    lib.dll.h_plant_init()
    rng = random.Random(13)
    now = 0
    applied_total = 0
    seq = 0
    last = None
    for k in range(400):
        now += 20
        junk = bytes(rng.randrange(256) for _ in range(rng.randint(0, 30)))
        assert lib.dll.h_plant_rx(junk, len(junk), now) == 0
        if k % 4 == 0:
            seq = (seq + 1) & 0xFF
            if last is None:
                continue
            f = bytearray(_control(seq, rng.randrange(4096), answer=last))
            if k % 8 == 0:
                f[3] ^= 0x10                                     # corrupted: CRC fails
            applied_total += lib.dll.h_plant_rx(bytes(f), len(f), now)
        last = lib.plant_tick(5, now)["sample"]
        assert 0 <= lib.plant_state()["duty_q12"] <= 4095
    assert 0 < applied_total <= 50


# ============================================================================ wired
@pytest.mark.parametrize("board", BOARDS)
def test_wired_step(build, design, board):
    lib = build(f"{board}-wired")
    assert lib.dll.h_wired_init(0) == 0
    ref = ReferenceController(design, "wired", board=board)
    s = ref.scale
    for k in range(300):
        counts = min(k // 3, 45)
        now = 20 * (k + 1)
        o = lib.wired_tick(counts, now)
        d = ref.on_tick(counts, now)
        assert o["sample"] == k & 0xFF
        assert o["y"] == lib.dll.h_speed(counts) and o["duty_q12"] == lib.dll.h_duty_q12(o["duty"])
        assert _rps(lib, o["r"]) == pytest.approx(ref.last["r"], abs=2.0**-lib.sig_frac)
        assert abs(o["duty"] - d) / s <= 1.0


# ============================================================================ the reference mirrors the node
CONTROLLERS = ["pi", "smith-exact", "smith-dfr", "adaptive-smith-dfr", "adaptive-smith-pade", "adaptive-smith-exact"]


def _scenario(rng, n=900):
    """A frame sequence with losses, echo delays, saturated holds, stopped spells and outages."""
    ev = []
    now = 0
    sample = 0
    stopped = 0
    for k in range(n):
        now += 20
        sample = (sample + 1) & 0xFF
        r = rng.random()
        if r < 0.08:
            continue                                              # uplink frame lost
        if r < 0.085:
            gap = rng.choice([5, 12, 40])                         # an outage
            for j in range(gap):
                ev.append(("loop", now + 20 * j))
            now += 20 * gap
            sample = (sample + gap) & 0xFF
        if rng.random() < 0.01:
            stopped = 1 - stopped
        ev.append(("frame", sample, rng.randint(0, 60), rng.choice([0, 3, 5, 255]) if rng.random() < 0.1 else 5,
                   STOPPED if stopped else 0, now + rng.randint(0, 19)))
        ev.append(("loop", now + 19))
    return ev


@pytest.mark.parametrize("board", BOARDS)
@pytest.mark.parametrize("variant", CONTROLLERS)
def test_reference_controller_mirrors_the_node(build, design, board, variant):
    """The same frames and loop() calls into the C node and wncs.sim.smith.ReferenceController: the restart
    decisions, link state and RTT estimates are identical, the duty within one count of the design's 8-bit
    unit (the fixed-point quantisation of the PI and predictor, as in tests/test_numeric_golden.py)."""
    name = f"{board}-controller-{variant}"
    lib = build(name)
    assert lib.dll.h_ctrl_init(0) == 0
    opts = golden.VARIANTS[name]
    ref = ReferenceController(design, opts.controller, opts.delay_model, None, board=board)
    rng = random.Random(zlib.crc32(name.encode()))  # stable across processes (str hash is salted)
    echo_q = []
    worst = 0.0
    restarts = 0
    for e in _scenario(rng):
        if e[0] == "loop":
            assert lib.dll.h_ctrl_loop(e[1]) == int(ref.on_loop(e[1]))
            continue
        _, sample, counts, hold, status, now = e
        echo = echo_q[-3] if len(echo_q) >= 3 else (echo_q[0] if echo_q else 0)   # the plant applied a frame 3 back
        o = lib.sensor(sample, counts, echo, hold, status, now)
        d = ref.on_sensor(sample, counts, echo, hold, status, now)
        echo_q.append(o["seq"])
        assert o["restarted"] == int(ref.last["restarted"])
        assert o["tau_ms"] == ref.last["tau_ms"]
        assert o["seq"] == ref.seq
        assert _rps(lib, o["r"]) == pytest.approx(ref.last["r"], abs=2.0**-lib.sig_frac)
        st = lib.ctrl_state()
        assert (st["link_up"], st["plant_stopped"], st["have_sample"], st["last_sample"]) == (
            int(ref.link_up), int(ref.plant_stopped), int(ref.have_sample), ref.last_sample)
        worst = max(worst, abs(o["duty"] - d) / ref.scale)
        restarts += o["restarted"]
    assert restarts >= 3                                          # the scenario exercises the restart rules
    assert worst <= 1.0, f"{name}: duty differs from the float reference by {worst:.3f} of {MODEL_FULL_SCALE} counts"
