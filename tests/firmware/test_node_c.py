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
import re
import subprocess
import zlib

import pytest

from conftest import ROOT
import goldens as golden
from wncs.firmware import protocol
from wncs.firmware.boards import load_board
from wncs.design.pipeline import pot_full_rps
from wncs.registry import MODEL_FULL_SCALE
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
        d.h_ctrl_time.argtypes = [u32, p]
        d.h_ctrl_pred_state.argtypes = [p]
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


# ============================================================================ units
def _consts(text):
    return {m.group(1): int(m.group(2)) for m in re.finditer(r"#define (WNCS_K_\w+) (-?\d+)u?\b", text)}


@pytest.mark.parametrize("name", ["uno-controller-pi", "uno-controller-adaptive-smith-dfr", "due-controller-pi"])
def test_speed_from_counts_every_count(build, design, name):
    """wncs_speed_from_counts for every 16-bit count is round_half_away(min(counts, SIG_MAX) rpc / 2^(rpc_frac -
    sig_frac)) saturated to the signal, with one saturation event exactly where it saturates: the general
    form, and on 16-bit words the whole-multiple form (the thesis motor: rpc = 20480 = 80 * 2^8, the product
    counts * 80) that the generator emits as WNCS_K_RPC_WHOLE (wncs.firmware.fixeddesign.speed_whole_multiple)."""
    lib = build(name)
    k = _consts(golden.render_variant(name, design)["lib/wncs/wncs_consts.h"])
    rpc, shift = k["WNCS_K_RPC"], k["WNCS_K_RPC_FRAC"] - k["WNCS_K_SIG_FRAC"]
    if name.startswith("uno"):
        assert rpc % 2**shift == 0  # the whole-multiple form is the one built here
        assert k["WNCS_K_RPC_WHOLE"] == rpc >> shift
    sig_max = 2 ** (lib.word_bits - 1) - 1
    lib.dll.wncs_sat_events_get.restype = ctypes.c_uint32 if lib.word_bits == 32 else ctypes.c_uint16
    for counts in range(0x10000):
        n = min(counts, sig_max)
        want = (n * rpc + (1 << (shift - 1) if shift else 0)) >> shift
        before = int(lib.dll.wncs_sat_events_get())
        got = int(lib.dll.h_speed(counts))
        events = int(lib.dll.wncs_sat_events_get()) - before
        assert (got, events) == ((sig_max, 1) if want > sig_max else (want, 0)), (counts, got, events, want)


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


@pytest.mark.parametrize("board", BOARDS)
def test_setpoint_window_ends_where_d_wraps(build, board):
    """The cached step window never reaches over d = now - t0 wrapping to 0 (there the profile restarts from
    t = 0, not at a multiple of the period): every ms across the wrap, entered from a step that would last
    past it, equals the % formula (the window's clamp in wncs_setpoint_at); then backwards over it."""
    lib = build(f"{board}-controller-pi")
    for ms, t0 in (([0, 4000, 8000, 12000], 5), ([250, 1000, 1700], 2**32 - 7), ([3], 0)):
        sig = [100 + 10 * k for k in range(len(ms))]
        lib.sp_config(SOURCES["profile"], ms, sig, 0)
        lib.dll.h_sp_init(t0)
        old = _old_setpoint(ms, sig)
        for now in list(range(t0 - 9000, t0 + 9000)) + list(range(t0 + 9000, t0 - 9000, -13)):
            now &= 0xFFFFFFFF
            assert lib.dll.h_sp_at(now) == old(now, t0), (ms, t0, now)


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
@pytest.mark.parametrize("gap", [1, 3, 40, 100])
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
    """Calls into the controller, in time order: ("frame", sample, counts, hold, status, t) arrivals with
    losses, late frames (past the overdue deadline: predicted first), echo holds, saturated holds, stopped
    spells, outages dropped or released as a burst, and ("loop", t) every 5 ms (on_time, then on_loop)."""
    ev = []
    k = 0
    sample = 0
    stopped = 0
    while k < n:
        k += 1
        sample = (sample + 1) & 0xFF
        if rng.random() < 0.01:
            stopped = 1 - stopped
        st = STOPPED if stopped else 0
        r = rng.random()
        if r < 0.08:
            continue                                              # uplink frame lost
        if r < 0.085:                                             # an outage: dropped, or held and released
            gap = rng.choice([5, 12, 40])
            if rng.random() < 0.5:
                release = 20 * (k + gap) + 3
                for j in range(gap):
                    ev.append((release, 0, ("frame", (sample + j) & 0xFF, rng.randint(0, 60), 5, st, release)))
            k += gap
            sample = (sample + gap) & 0xFF
            continue
        hold = rng.choice([0, 3, 5, 255]) if rng.random() < 0.1 else 5
        delay = rng.randint(2, 9) + (rng.choice([14, 22, 33]) if rng.random() < 0.06 else 0)   # some come late
        t = 20 * k + delay
        ev.append((t, 0, ("frame", sample, rng.randint(0, 60), hold, st, t)))
    for t in range(0, 20 * (k + 2), 5):
        ev.append((t, 1, ("loop", t)))
    ev.sort(key=lambda e: (e[0], e[1]))
    return [e[2] for e in ev]


@pytest.mark.parametrize("board", BOARDS)
@pytest.mark.parametrize("variant", CONTROLLERS)
def test_reference_controller_mirrors_the_node(build, design, board, variant):
    """The same frames and loop() calls into the C node and wncs.sim.smith.ReferenceController: the restart,
    prediction, late- and early-frame decisions, link state and RTT estimates are identical, the duty within
    one count of the design's 8-bit unit (the fixed-point quantisation of the PI and predictor, as in
    tests/firmware/test_numeric_golden.py)."""
    name = f"{board}-controller-{variant}"
    lib = build(name)
    assert lib.dll.h_ctrl_init(0) == 0
    opts = golden.VARIANTS[name]
    ref = ReferenceController(design, opts.controller, opts.delay_model, None, board=board)
    rng = random.Random(zlib.crc32(name.encode()))  # stable across processes (str hash is salted)
    echo_q = []
    worst = 0.0
    seen = {"restarted": 0, "predicted": 0, "silent": 0}
    out = (I64 * 10)()

    def check(o, d):
        assert (o["frame_len"] != 0) == (d is not None)
        if d is None:
            seen["silent"] += 1
            return
        echo_q.append(o["seq"])
        assert o["seq"] == ref.seq
        assert o["tau_ms"] == ref.last["tau_ms"]
        assert o["sample"] == ref.last_sample
        assert _rps(lib, o["r"]) == pytest.approx(ref.last["r"], abs=2.0**-lib.sig_frac)
        seen["predicted"] += int(ref.last["predicted"])
        return abs(o["duty"] - d) / ref.scale

    for e in _scenario(rng):
        if e[0] == "loop":
            t = e[1]
            got = lib.dll.h_ctrl_time(t, out)
            d = ref.on_time(t)
            if got:
                o = dict(zip(("duty", "tau_ms", "r", "y", "y_fb", "restarted", "sample", "frame_len", "seq", "q12"), out[:]))
                worst = max(worst, check(o, d))
            else:
                assert d is None
            assert lib.dll.h_ctrl_loop(t) == int(ref.on_loop(t))
            continue
        _, sample, counts, hold, status, now = e
        echo = echo_q[-3] if len(echo_q) >= 3 else (echo_q[0] if echo_q else 0)   # the plant applied a frame 3 back
        o = lib.sensor(sample, counts, echo, hold, status, now)
        d = ref.on_sensor(sample, counts, echo, hold, status, now)
        assert o["restarted"] == int(ref.last["restarted"])
        w = check(o, d)
        worst = max(worst, w or 0.0)
        st = lib.ctrl_state()
        assert (st["link_up"], st["plant_stopped"], st["have_sample"], st["last_sample"], st["seq"]) == (
            int(ref.link_up), int(ref.plant_stopped), int(ref.have_sample), ref.last_sample, ref.seq)
        seen["restarted"] += o["restarted"]
    # the scenario exercises the restart rules, the predictions and the frames that do not step the loop
    assert seen["restarted"] >= 3 and seen["predicted"] >= 50 and seen["silent"] >= 20, seen
    assert worst <= 1.0, f"{name}: duty differs from the float reference by {worst:.3f} of {MODEL_FULL_SCALE} counts"


# ============================================================================ loss tolerance
def _pred_state(lib):
    out = (I64 * 5)()
    lib.dll.h_ctrl_pred_state(out)
    return dict(zip(("expect_ms", "duty_in_use", "yhat_d", "yhat", "overdue_ms"), out[:]))


def _time(lib, now):
    out = (I64 * 10)()
    if not lib.dll.h_ctrl_time(now, out):
        return None
    return dict(zip(("duty", "tau_ms", "r", "y", "y_fb", "restarted", "sample", "frame_len", "seq", "q12"), out[:]))


def _measured(lib, k, now, counts=30, status=0, echo=None):
    """Sensor frame of sample k, the probe predictor stepped alike; returns (out, probe y_fb)."""
    fb = lib.dll.h_probe_feedback(int(lib.dll.h_speed(counts)))
    o = lib.sensor(k & 0xFF, counts, echo=k - 3 if echo is None else echo, hold=5, status=status, now=now)
    return o, fb


@pytest.mark.parametrize("board", BOARDS)
def test_controller_predicts_an_overdue_sample(build, board):
    """Sample 10's frame does not come: overdue_ms after its expected arrival (Ts after frame 9's) the model
    steps over it (its prediction y = yhat_d, y_fb = yhat: bit for bit a bare predictor's step), the answer
    (sample 10) repeats the duty in use, the RTT estimate does not grow; frame 11 then steps the loop once
    (no catch-up)."""
    lib = build(f"{board}-controller-smith-exact")
    lib.dll.h_ctrl_init(0)
    lib.dll.h_probe_reset()
    for k in range(10):
        o, fb = _measured(lib, k, 20 + 20 * k)
        assert o["y_fb"] == fb and o["frame_len"] > 0
        lib.dll.h_probe_sent(o["duty"])
    ps = _pred_state(lib)
    assert ps["expect_ms"] == 200 + 20 and ps["duty_in_use"] == o["duty"]
    over = ps["overdue_ms"]
    assert over == lib.ts_ms // 2                            # the default link.overdue_s: Ts/2
    assert _time(lib, 220 + over - 1) is None                # not yet overdue
    tau = o["tau_ms"]
    p = _time(lib, 220 + over)
    assert p is not None and p["sample"] == 10 and p["seq"] == o["seq"] + 1
    assert p["duty"] == o["duty"] and p["q12"] == lib.dll.h_duty_q12(o["duty"])   # the duty in use again
    assert p["tau_ms"] == tau                                # a lost sensor frame is no vacant sample
    yh_minus_yd = lib.dll.h_probe_feedback(0)                # the probe steps over the sample: yhat - yhat_d
    lib.dll.h_probe_sent(p["duty"])
    after = _pred_state(lib)
    assert (p["y"], p["y_fb"]) == (after["yhat_d"], after["yhat"])
    assert p["y_fb"] - p["y"] == yh_minus_yd
    assert after["expect_ms"] == 220 + 20
    assert _time(lib, 220 + over + 1) is None                # one sample per deadline
    o, fb = _measured(lib, 11, 240 + 3)
    assert o["frame_len"] > 0 and o["sample"] == 11 and o["y_fb"] == fb   # stepped once, as the probe
    # five samples in a row lost: five predictions, one per deadline, Ts apart
    got = [_time(lib, t) for t in range(243 + 20 + over - 1, 243 + 20 * 6 + over, 1)]
    preds = [g for g in got if g is not None]
    assert [g["sample"] for g in preds] == [12, 13, 14, 15, 16]


@pytest.mark.parametrize("board", BOARDS)
def test_controller_late_frame_after_a_prediction_does_not_step_twice(build, board):
    """The frame of a sample already predicted: nothing sent, no PI step, the model not stepped (it stepped
    over the sample with the duty the plant was given); its echo is an RTT measurement, the next deadline
    Ts after it."""
    lib = build(f"{board}-controller-adaptive-smith-dfr")
    lib.dll.h_ctrl_init(0)
    for k in range(10):
        o = lib.sensor(k, 30, echo=k - 3 if k > 3 else 0, hold=5, now=20 + 20 * k)
    over = _pred_state(lib)["overdue_ms"]
    p = _time(lib, 220 + over)
    assert p is not None and p["sample"] == 10
    st0, ps0 = lib.ctrl_state(), _pred_state(lib)
    late = lib.sensor(10, 44, echo=7, hold=5, now=220 + over + 4)
    assert late["frame_len"] == 0 and late["seq"] == -1
    st1, ps1 = lib.ctrl_state(), _pred_state(lib)
    assert (st1["seq"], st1["integ"], st1["yhat"], st1["u_prev"], st1["last_sample"]) == (
        st0["seq"], st0["integ"], st0["yhat"], st0["u_prev"], 10)
    assert (ps1["yhat_d"], ps1["duty_in_use"]) == (ps0["yhat_d"], ps0["duty_in_use"])
    assert late["tau_ms"] == p["tau_ms"]                        # reported; the estimator samples at the next step
    assert ps1["expect_ms"] == 220 + over + 4 + 20
    assert _time(lib, 220 + over + 4 + 20 + over - 1) is None
    # a duplicate of it, or an older frame, changes nothing either
    again = lib.sensor(9, 50, echo=7, hold=5, now=250)
    assert again["frame_len"] == 0 and lib.ctrl_state()["seq"] == st0["seq"]
    assert _pred_state(lib)["expect_ms"] == 250 + 2 * 20          # one behind: due 2 Ts after it
    nxt = lib.sensor(11, 30, echo=7, hold=5, now=262)            # echo 7 again: already measured, ignored
    assert nxt["frame_len"] > 0 and nxt["tau_ms"] == 220 + over + 4 - (20 + 20 * 6) - 5   # the late frame's


@pytest.mark.parametrize("board", BOARDS)
def test_controller_released_burst_steps_the_model_not_the_pi(build, board):
    """After an outage held back and released (frames of consecutive samples arriving together), the first
    frame restarts the loop and is answered; the others (less than Ts/4 after the previous one) step the
    model with their measurements but not the PI, and are answered with the duty in use (the plant applies
    the newest answer it accepts); the next frame on time steps the PI again."""
    lib = build(f"{board}-controller-smith-exact")
    lib.dll.h_ctrl_init(0)
    lib.dll.h_probe_reset()
    for k in range(10):
        lib.sensor(k, 30, echo=max(k - 3, 0), hold=5, now=20 + 20 * k)
    t_down = 200 + lib.missed * lib.ts_ms + 1
    assert lib.dll.h_ctrl_loop(t_down) == 0                     # link down
    rel = t_down + 500
    outs = [lib.sensor(40 + j, 30 + j, echo=9, hold=255, now=rel + (j > 0)) for j in range(8)]
    assert outs[0]["restarted"] == 1 and outs[0]["frame_len"] > 0
    lib.dll.h_probe_feedback(int(lib.dll.h_speed(30)))         # the probe: the restart frame from rest ...
    lib.dll.h_probe_sent(outs[0]["duty"])
    integ = lib.ctrl_state()["integ"]
    for j in range(1, 8):
        o = outs[j]                                             # ... the burst: the duty in use, no PI step
        assert o["frame_len"] > 0 and o["sample"] == 40 + j and o["seq"] == outs[0]["seq"] + j
        assert o["duty"] == outs[0]["duty"] and o["q12"] == lib.dll.h_duty_q12(outs[0]["duty"])
        assert o["y_fb"] == lib.dll.h_probe_feedback(int(lib.dll.h_speed(30 + j)))  # the model steps
    st = lib.ctrl_state()
    assert st["last_sample"] == 47 and st["integ"] == integ
    o = lib.sensor(48, 30, echo=9, hold=255, now=rel + 15)     # the next frame, on time: answered
    assert o["frame_len"] > 0 and o["restarted"] == 0 and o["y_fb"] == lib.dll.h_probe_feedback(int(lib.dll.h_speed(30)))


@pytest.mark.parametrize("board", BOARDS)
def test_controller_burst_test_takes_the_whole_32_bit_gap(build, board):
    """A frame whose arrival is within Ts/4 of the previous one in the low 16 bits of millis() only (65,536 ms
    + 1 later, the watchdog not run in between) is no burst: the PI steps. The step tests the low 16 bits
    first and the whole gap after; the same frame 1 ms later is a burst (the duty in use, the integral kept)."""
    got = {}
    for gap in (1, 65_537):
        lib = build(f"{board}-controller-smith-exact")
        lib.dll.h_ctrl_init(0)
        for k in range(10):
            last = lib.sensor(k, 38, echo=max(k - 3, 0), hold=5, now=20 + 20 * k)
        integ = lib.ctrl_state()["integ"]
        o = lib.sensor(10, 20, echo=7, hold=5, now=200 + gap)
        got[gap] = (o["duty"] == last["duty"], lib.ctrl_state()["integ"] == integ, o["frame_len"] > 0)
    assert got[1] == (True, True, True)          # a burst's frame: the duty in use, no PI step
    assert got[65_537] == (False, False, True)   # a frame 65.5 s later: the PI steps


@pytest.mark.parametrize("board", BOARDS)
def test_controller_stopped_holds_the_model_at_rest(build, board):
    """While the plant reports STOPPED (it applies 0) the PI and the model are held at rest, whatever is
    sent (y_fb = y, no wind-up), predicted samples included; at the first frame without STOPPED the model
    starts from rest with the last duty sent (the plant applies our answers again): bit for bit a bare
    predictor fed so."""
    lib = build(f"{board}-controller-smith-exact")
    lib.dll.h_ctrl_init(0)
    now = 20
    for k in range(10):
        lib.sensor(k, 30, echo=max(k - 3, 0), hold=5, now=now)
        now += 20
    integ = None
    for k in range(10, 20):                                     # stopped: the model never leaves rest
        o = lib.sensor(k, 10, echo=6, hold=255, status=STOPPED, now=now)
        assert o["y_fb"] == o["y"] and lib.ctrl_state()["yhat"] == 0
        integ = lib.ctrl_state()["integ"] if integ is None else integ
        assert lib.ctrl_state()["integ"] == integ              # the same one-step integral every time
        now += 20
    p = _time(lib, now + 20)                                    # sample 20 overdue: predicted, still at rest
    assert p is not None and p["sample"] == 20 and p["duty"] == o["duty"] and lib.ctrl_state()["yhat"] == 0
    lib.dll.h_probe_reset()
    lib.dll.h_probe_sent(p["duty"])
    fb = lib.dll.h_probe_feedback(int(lib.dll.h_speed(12)))
    o = lib.sensor(21, 12, echo=o["seq"], hold=4, status=0, now=now + 25)
    assert o["restarted"] == 0 and o["y_fb"] == fb
    assert fb != o["y"]                                          # the duty in use is in the model


@pytest.mark.parametrize("board", BOARDS)
def test_controller_predictions_never_run_away_from_the_samples(build, board):
    """The plant's samples stall while frames stop (no outage yet): the controller predicts one sample per
    deadline. Frames of older samples then take the late path and push the next deadline (behind + 1) Ts
    on, so the predictions stop until the frames catch up; a frame 16 or more samples behind (more than
    were ever predicted: a plant that restarted within the failsafe time) is measured again at once."""
    lib = build(f"{board}-controller-adaptive-smith-dfr")
    lib.dll.h_ctrl_init(0)
    for k in range(10):
        lib.sensor(k, 30, echo=max(k - 3, 0), hold=5, now=20 + 20 * k)
    over = _pred_state(lib)["overdue_ms"]
    preds = [p for p in (_time(lib, t) for t in range(201, 311)) if p is not None]
    assert [p["sample"] for p in preds] == [10, 11, 12, 13, 14]
    now = 315
    o = lib.sensor(10, 30, echo=7, hold=5, now=now)            # 4 behind: late, next due 5 Ts on
    assert o["frame_len"] == 0 and _pred_state(lib)["expect_ms"] == now + 5 * 20
    assert all(_time(lib, t) is None for t in range(now, now + 5 * 20 + over))
    for j in range(1, 5):                                       # 11..14 come: late, no step
        assert lib.sensor(10 + j, 30, echo=7, hold=5, now=now + 20 * j)["frame_len"] == 0
    o = lib.sensor(15, 30, echo=8, hold=5, now=now + 100)       # caught up: measured and answered
    assert o["frame_len"] > 0 and o["sample"] == 15
    # a frame 20 samples behind (a plant restarted within the failsafe time): measured again at once
    o = lib.sensor((15 - 20) & 0xFF, 30, echo=9, hold=5, now=now + 120)
    assert o["frame_len"] > 0 and o["sample"] == (15 - 20) & 0xFF and lib.ctrl_state()["last_sample"] == (15 - 20) & 0xFF
