"""The portable C runtime (firmware/wncs_*.c) against float references.

The runtime is compiled with the host gcc for both word sizes
(-DWNCS_WORD_BITS=16 models the Uno, 32 the Due) into a shared library driven
through ctypes (tests/c/harness.c hides struct layouts behind opaque buffers),
and cross-compiled for the ATmega328P and the Cortex-M3. Its bit-exact Python
twin is the MicroPython runtime (firmware/mpy/, wncs.sim.mpyref), run under
CPython at the same word size: the same integers and the same saturation events. Every build gets the
generated ``wncs_variants.h`` (wncs.firmware.variants, from the registry), as a
generated project's ``lib/wncs/`` does.
"""

from __future__ import annotations

import ctypes
import math
import re
import shutil
import subprocess
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.signal

from conftest import ROOT
from wncs.firmware import variants
from wncs.firmware.fixedpoint import allpass_table, choose_q, pi_config, quantisation_report
from wncs.sim.mpyref import load_runtime
from wncs.registry import AntiWindup

PI_MODES = AntiWindup.values()

FW = ROOT / "firmware"
RUNTIME = ["wncs_fixed.c", "wncs_df1.c", "wncs_pi.c", "wncs_rtt.c", "wncs_smith.c", "wncs_fresh.c", "wncs_log.c"]
#: cross-compiled too (they include the generated protocol header; tests/firmware/test_node_c.py runs them on the host)
CROSS = RUNTIME + ["wncs_node.c", "wncs_guard.c"]
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]

TS = 0.02
TS_MS = 20
PLANT = ([4.159], [1.0, 3.888])  # thesis eq. 2.23/2.26, PWM counts -> rps


# --------------------------------------------------------------------------- build
class Lib:
    """ctypes view of one build of the runtime."""

    def __init__(self, path: Path, word_bits: int):
        self.dll = ctypes.CDLL(str(path))
        self.word_bits = word_bits
        self.sig = ctypes.c_int16 if word_bits == 16 else ctypes.c_int32
        self.np_sig = np.int16 if word_bits == 16 else np.int32
        self.sig_max = (1 << (word_bits - 1)) - 1
        self.sig_min = -(1 << (word_bits - 1))
        self.acc_max = (1 << (2 * word_bits - 1)) - 1
        self.acc_min = -(1 << (2 * word_bits - 1))
        d = self.dll
        P = ctypes.c_void_p
        i64, ci = ctypes.c_int64, ctypes.c_int
        for name in ("acc_add", "acc_sub", "sig_add", "sig_sub"):
            f = getattr(d, "wncs_h_" + name)
            f.argtypes, f.restype = [i64, i64], i64
        for name in ("rshift_round", "shl_sat", "sig_from_acc"):
            f = getattr(d, "wncs_h_" + name)
            f.argtypes, f.restype = [i64, ci], i64
        for name in ("df1", "pi", "rtt", "smith"):
            getattr(d, f"wncs_h_sizeof_{name}").restype = ctypes.c_size_t
        d.wncs_h_word_bits.restype = ci
        d.wncs_sat_events_get.restype = ctypes.c_uint32 if word_bits == 32 else ctypes.c_uint16
        d.wncs_df1_init.argtypes = [P, ctypes.c_uint8, P, P, ctypes.c_uint8]
        d.wncs_df1_init.restype = ci
        d.wncs_df1_step.argtypes, d.wncs_df1_step.restype = [P, self.sig], self.sig
        d.wncs_h_df1_run.argtypes = [P, P, P, ctypes.c_uint32]
        d.wncs_h_pi_init.argtypes = [P, i64, i64, i64] + [ci] * 9
        d.wncs_h_pi_init.restype = ci
        d.wncs_h_pi_run.argtypes = [P, P, P, P, ctypes.c_uint32]
        d.wncs_pi_step.argtypes, d.wncs_pi_step.restype = [P, self.sig, self.sig], ctypes.c_int16
        d.wncs_rtt_init.argtypes = [P, ctypes.c_uint16, ctypes.c_uint16]
        d.wncs_rtt_on_send.argtypes = [P, ctypes.c_uint8, ctypes.c_uint32]
        d.wncs_rtt_on_recv.argtypes = [P, ctypes.c_uint8, ctypes.c_uint32, ctypes.c_uint16]
        d.wncs_rtt_on_recv.restype = ci
        d.wncs_rtt_sample.argtypes, d.wncs_rtt_sample.restype = [P, ctypes.c_uint32], ctypes.c_uint16
        d.wncs_h_smith_init.argtypes = [P, ci, ci, ci, ci, P, P, ci, P, ci, ci, ci, ci]
        d.wncs_h_smith_init.restype = ci
        d.wncs_h_smith_run.argtypes = [P] * 7 + [ctypes.c_uint32]
        d.wncs_smith_feedback.argtypes, d.wncs_smith_feedback.restype = [P, self.sig], self.sig
        d.wncs_smith_sent.argtypes = [P, ctypes.c_int16]
        assert d.wncs_h_word_bits() == word_bits

    def new(self, what: str):
        """An 8-byte aligned, zeroed buffer for a runtime struct."""
        n = getattr(self.dll, f"wncs_h_sizeof_{what}")()
        return (ctypes.c_uint64 * ((n + 7) // 8))()

    def arr(self, values, ctype=None):
        ctype = ctype or self.sig
        values = [int(v) for v in values]
        return (ctype * len(values))(*values)

    @property
    def sat_events(self) -> int:
        return int(self.dll.wncs_sat_events_get())

    def df1(self, b, a, frac):
        f = self.new("df1")
        order = len(b) - 1
        assert self.dll.wncs_df1_init(f, order, self.arr(b), self.arr(a if len(a) else [0]), frac) == 0
        return f

    def df1_run(self, f, xs):
        x = self.arr(xs)
        y = (self.sig * len(xs))()
        self.dll.wncs_h_df1_run(f, x, y, len(xs))
        return np.array(y[:], dtype=np.int64)


def _generated_include(out: Path) -> Path:
    """A folder holding the generated ``wncs_variants.h`` (the runtime includes it)."""
    out.mkdir(parents=True, exist_ok=True)
    variants.write_c(out / variants.HEADER)
    return out


def _build(out: Path, word_bits: int) -> Path:
    so = out / f"libwncs{word_bits}.so"
    gen = _generated_include(out / "generated")
    cmd = ["gcc", *CFLAGS, "-O2", "-shared", "-fPIC", f"-DWNCS_WORD_BITS={word_bits}", f"-I{FW}", f"-I{gen}",
           *[str(FW / f) for f in RUNTIME], str(ROOT / "tests" / "c" / "harness.c"), "-o", str(so)]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    return so


@pytest.fixture(scope="module", params=[16, 32], ids=["w16", "w32"])
def lib(request, tmp_path_factory):
    return Lib(_build(tmp_path_factory.mktemp(f"w{request.param}"), request.param), request.param)


@pytest.fixture
def ref(lib):
    """The Python twin of the C runtime at the library's word size (the MicroPython runtime under CPython)."""
    return load_runtime(lib.word_bits)


def _pi_ref(ref, cfg: dict):
    """The Python PI of a ``pi_config`` (its fields in the C struct's order)."""
    return ref.wncs_pi.PI(tuple(cfg[k] for k in ("kp", "ki_ts", "kb", "kp_frac", "ki_frac", "kb_frac", "sig_frac",
                                                "i_frac", "mode", "u_min", "u_max", "threshold")))


# --------------------------------------------------------------------------- plant model
def _zoh_plant():
    """ZOH model of G(s) = 4.159/(s+3.888) at Ts = 0.02 in z^-1 coefficients (python-control)."""
    g = control.sample_system(control.tf(*PLANT), TS, method="zoh")
    num = np.asarray(g.num[0][0], float)
    den = np.asarray(g.den[0][0], float)
    num = np.concatenate([np.zeros(len(den) - len(num)), num])  # z^-1 form: pad to den's length
    return num / den[0], den / den[0]


def test_zoh_plant_matches_closed_form():
    # independent derivation: G = K/(s+p) -> ZOH: b1 = (K/p)(1 - e^{-pT}), a1 = -e^{-pT}
    num, den = _zoh_plant()
    p = math.exp(-3.888 * TS)
    assert num[0] == 0.0
    assert num[1] == pytest.approx(4.159 / 3.888 * (1 - p), rel=1e-9)  # float round-off only
    assert den[1] == pytest.approx(-p, rel=1e-12)
    assert num[1] == pytest.approx(0.0800, abs=5e-5)  # the ~0.0800/(z-0.9252) of the brief
    assert -den[1] == pytest.approx(0.9252, abs=5e-5)


def _duty_steps(rng, n):
    """Piecewise-constant random PWM duties 0..255 (hold 5..60 samples), plus the extremes."""
    out = []
    while len(out) < n:
        out += [int(rng.choice([0, 255, rng.integers(0, 256)]))] * int(rng.integers(5, 60))
    return np.array(out[:n])


def test_df1_plant_tracks_float_within_report_bound(lib, ref):
    num, den = _zoh_plant()
    rep = quantisation_report(num, den, lib.word_bits, input_range=255.0)
    s = rep.signal_q.frac_bits
    assert rep.output_fits and not rep.acc_may_saturate
    duty = _duty_steps(np.random.default_rng(1), 1500)
    f = lib.df1(rep.num_int, rep.den_int, rep.coef_q.frac_bits)
    y_c = lib.df1_run(f, duty << s)  # duties are integers: the input is exact in Q(S)
    # bit-exact against the Python model
    model = ref.wncs_df1.DF1(len(rep.den_int), list(rep.num_int), list(rep.den_int), rep.coef_q.frac_bits)
    np.testing.assert_array_equal(y_c, [model.step(int(x)) for x in duty << s])
    # float reference: the same difference equation in double precision
    y_f = np.zeros(len(duty))
    for k in range(len(duty)):
        y_f[k] = num[1] * (duty[k - 1] if k else 0) - den[1] * (y_f[k - 1] if k else 0)
    err = np.max(np.abs(y_c * 2.0**-s - y_f))
    # the bound of quantisation_report is a worst case (l1 norms), so it must hold;
    # it must also be tight enough to matter: below one encoder step (2.5 rps) on
    # the Uno and below 1e-3 rps on the Due.
    assert err <= rep.error_bound
    assert rep.error_bound < (2.5 if lib.word_bits == 16 else 1e-3)
    assert err > 0  # quantisation is visible, so the comparison is not vacuous


# --------------------------------------------------------------------------- PI
def _round_half_away(x):
    return math.copysign(math.floor(abs(x) + 0.5), x)


def pi_float(kp, ki_ts, r, y, mode, u_min=0.0, u_max=255.0, thr=255.0, kb=1.0):
    """docs/formats.md "The PI position algorithm", followed literally, in float."""
    I = 0.0
    out = []

    def clamp(u):
        return min(max(u, u_min), u_max)

    for rk, yk in zip(r, y):
        e = rk - yk
        I_new = I + ki_ts * e
        u_raw = kp * e + I_new
        if mode == "none":
            I = I_new
            u = clamp(u_raw)
        elif mode == "thesis":
            I = I_new
            if u_raw > u_max:
                u, I = u_max, thr
            elif u_raw < u_min:
                u, I = u_min, u_min
            else:
                u = u_raw
        elif mode == "clamp":
            if (u_raw > u_max and e > 0) or (u_raw < u_min and e < 0):
                u = clamp(kp * e + I)
            else:
                I = I_new
                u = clamp(u_raw)
        elif mode == "backcalc":
            I = I_new + kb * (clamp(u_raw) - u_raw)
            u = clamp(u_raw)
        out.append(clamp(_round_half_away(u)))
    return np.array(out)


def _pi_inputs(rng, n):
    """Setpoint steps and a lagging, sometimes stalled speed: wind-up in both directions."""
    r, y = [], []
    yk = 0.0
    while len(r) < n:
        level = float(rng.uniform(0, 250))
        stall = rng.random() < 0.3
        for _ in range(int(rng.integers(10, 50))):
            target = 0.0 if stall else level + float(rng.normal(0, 3))
            yk += 0.15 * (target - yk)
            r.append(level)
            y.append(max(0.0, yk))
    return np.array(r[:n]), np.array(y[:n])


@pytest.mark.parametrize("mode", PI_MODES)
def test_pi_duty_within_one_count_of_float(lib, ref, mode):
    kp, ki_ts = 1.69, 7.44 * TS  # thesis eq. 2.69/2.70
    s = choose_q(300.0, lib.word_bits, max_frac=lib.word_bits - 1).frac_bits  # |r|,|y|,|e| <= 300 rps
    cfg = pi_config(kp, ki_ts, lib.word_bits, s, mode=mode, backcalc_gain=0.5)
    fpi = _pi_ref(ref, cfg)
    rng = np.random.default_rng(7)
    r, y = _pi_inputs(rng, 400)
    ri, yi = (np.array([fpi_q for fpi_q in np.round(v * 2.0**s)], dtype=np.int64) for v in (r, y))
    pi = lib.new("pi")
    assert lib.dll.wncs_h_pi_init(pi, *[cfg[k] for k in ("kp", "ki_ts", "kb", "kp_frac", "ki_frac", "kb_frac",
                                                        "sig_frac", "i_frac", "mode", "u_min", "u_max",
                                                        "threshold")]) == 0
    duty = (ctypes.c_int16 * len(r))()
    lib.dll.wncs_h_pi_run(pi, lib.arr(ri), lib.arr(yi), duty, len(r))
    d_c = np.array(duty[:])
    np.testing.assert_array_equal(d_c, [fpi.step(int(a), int(b)) for a, b in zip(ri, yi)])  # bit-exact twin
    # float reference on the same (quantised) measurements with the unquantised gains:
    # the only differences are gain rounding (relative 2^-15 / 2^-31 at worst) and the
    # rounding of the product terms, far below a count, so after rounding to integer
    # duties they may differ by at most the one count of a .5 boundary.
    d_f = pi_float(kp, ki_ts, ri * 2.0**-s, yi * 2.0**-s, mode, kb=0.5)
    assert np.max(np.abs(d_c - d_f)) <= 1
    assert np.mean(d_c == d_f) > 0.95
    assert (d_c == 255).any() and (d_c == 0).any()  # both limits were hit


def test_pi_inputs_separate_the_modes():
    # the PI test above can only catch a wrong anti-windup branch if the modes
    # respond differently to its inputs
    r, y = _pi_inputs(np.random.default_rng(7), 400)
    outs = {m: pi_float(1.69, 0.1488, r, y, m, kb=0.5) for m in PI_MODES}
    for i, a in enumerate(PI_MODES):
        for b in PI_MODES[i + 1:]:
            assert np.sum(np.abs(outs[a] - outs[b]) > 1) > 5, (a, b)


def test_pi_rejects_bad_config(lib):
    pi = lib.new("pi")
    good = [1, 1, 1, 10, 10, 10, 4, 20, 1, 0, 255, 255]
    assert lib.dll.wncs_h_pi_init(pi, *good) == 0
    for i, bad in ((8, 4), (9, 300), (7, 3)):  # unknown mode, u_min > u_max, i_frac < sig_frac
        cfg = list(good)
        cfg[i] = bad
        assert lib.dll.wncs_h_pi_init(pi, *cfg) == -1


# --------------------------------------------------------------------------- RTT
TABLE_41_SENDS = [(50, 0), (60, 23), (70, 45), (80, 74), (90, 83), (100, 108), (110, 124), (120, 143), (130, 167)]
TABLE_41_RECVS = [(50, 74), (60, 83), (70, 108), (80, 124), (90, 143), (100, 167), (110, 184)]
TABLE_41_EST = [0, 20, 40, 60, 74, 60, 63, 50, 60]


def _rtt(lib, ts=TS_MS, max_ms=500):
    r = lib.new("rtt")
    lib.dll.wncs_rtt_init(r, ts, max_ms)
    return r


def test_rtt_table_4_1_exact(lib):
    r = _rtt(lib)
    ev = [(t, 0, i) for i, t in TABLE_41_SENDS] + [(t, 1, i) for i, t in TABLE_41_RECVS]
    ev += [(t, 2, None) for t in range(0, 161, 20)]
    est = []
    for t, kind, i in sorted(ev, key=lambda e: (e[0], e[1])):
        if kind == 0:
            lib.dll.wncs_rtt_on_send(r, i, t)
        elif kind == 1:
            assert lib.dll.wncs_rtt_on_recv(r, i, t, 0) == 1
        else:
            est.append(lib.dll.wncs_rtt_sample(r, t))
    assert est == TABLE_41_EST


def test_rtt_vacant_sampling_and_outage_clamp(lib):
    r = _rtt(lib, max_ms=500)
    lib.dll.wncs_rtt_on_send(r, 1, 0)
    assert [lib.dll.wncs_rtt_sample(r, t) for t in (0, 20, 40, 60)] == [0, 20, 40, 60]
    assert lib.dll.wncs_rtt_on_recv(r, 1, 70, 0) == 1
    assert lib.dll.wncs_rtt_sample(r, 80) == 70
    assert lib.dll.wncs_rtt_sample(r, 100) == 90  # vacant: grows by Ts from the measurement
    est = [lib.dll.wncs_rtt_sample(r, 100 + 20 * k) for k in range(1, 100)]
    assert max(est) == 500 and est[-1] == 500  # outage: clamped at max_ms
    # the clamp also protects the uint16 estimate itself: 65535 never wraps
    r = _rtt(lib, max_ms=65535)
    est = [lib.dll.wncs_rtt_sample(r, 20 * k) for k in range(4000)]
    assert est[-1] == 65535 and all(b >= a for a, b in zip(est, est[1:]))


def test_rtt_message_rejection_keeps_most_recent(lib):
    r = _rtt(lib)
    lib.dll.wncs_rtt_sample(r, 0)
    for i, t in ((1, 0), (2, 5), (3, 10)):
        lib.dll.wncs_rtt_on_send(r, i, t)
    for i, t in ((1, 61), (3, 65), (2, 70)):  # three replies in one period: the last one counts
        assert lib.dll.wncs_rtt_on_recv(r, i, t, 0) == 1
    assert lib.dll.wncs_rtt_sample(r, 80) == 65  # message 2: 70 - 5


def test_rtt_rejects_unknown_stale_duplicate_and_applies_hold(lib):
    r = _rtt(lib)
    assert lib.dll.wncs_rtt_on_recv(r, 9, 10, 0) == 0  # never sent
    for k in range(33):  # ids 0..32: id 0's slot now holds id 32
        lib.dll.wncs_rtt_on_send(r, k, 10 * k)
    assert lib.dll.wncs_rtt_on_recv(r, 0, 400, 0) == 0  # stale
    assert lib.dll.wncs_rtt_on_recv(r, 32, 400, 15) == 1  # 400 - 320 - 15
    assert lib.dll.wncs_rtt_on_recv(r, 32, 410, 0) == 0  # duplicate reply
    assert lib.dll.wncs_rtt_on_recv(r, 31, 320, 20) == 0  # hold longer than the round trip
    assert lib.dll.wncs_rtt_sample(r, 400) == 65  # only the accepted measurement counted
    assert lib.dll.wncs_rtt_sample(r, 420) == 85  # then vacant growth


def test_rtt_survives_millis_wrap(lib):
    r = _rtt(lib)
    lib.dll.wncs_rtt_sample(r, 0)
    t0 = 2**32 - 30
    lib.dll.wncs_rtt_on_send(r, 7, t0)
    assert lib.dll.wncs_rtt_on_recv(r, 7, (t0 + 74) % 2**32, 0) == 1
    assert lib.dll.wncs_rtt_sample(r, (t0 + 80) % 2**32) == 74


# --------------------------------------------------------------------------- Smith
SERIES = {"pade": (0.5, 1.0 / 12.0), "dfr": (0.49, 0.0954)}  # Table 4.2
KIND = {"exact": 0, "pade": 1, "dfr": 2}
TAU_MAX_MS = 511


def tustin_allpass_den(a1, a2, tau, ts):
    """Denominator (z^0, z^-1, z^-2) of the Tustin image of 1 + a1 x + a2 x^2, x = s tau.

    (z+1)^2 + a1 A (z^2-1) + a2 A^2 (z-1)^2, A = 2 tau/ts (thesis eq. 4.19 with 2/Ts = 100);
    the numerator (series 1 - a1 x + a2 x^2) is the reversed denominator.
    """
    A = 2.0 * tau / ts
    return np.array([1 + a1 * A + a2 * A * A, 2 - 2 * a2 * A * A, 1 - a1 * A + a2 * A * A])


def smith_float(num, den, kind, taus_ms, y_meas, duty):
    """docs/formats.md Smith predictor in float: y_fb = y_meas + yhat - yhat_d."""
    n = len(duty)
    yhat = np.zeros(n)
    for k in range(n):  # Ghat (b0 = 0) driven by the duty sent at k-1
        yhat[k] = num[1] * (duty[k - 1] if k else 0) - den[1] * (yhat[k - 1] if k else 0)
    yd = np.zeros(n)
    xh, yh = [0.0, 0.0], [0.0, 0.0]
    for k in range(n):
        tau = taus_ms[k] / 1000.0
        if kind == "exact":
            d = taus_ms[k] / TS_MS
            m, f = int(d), d - int(d)
            y0 = yhat[k - m] if k - m >= 0 else 0.0
            y1 = yhat[k - m - 1] if k - m - 1 >= 0 else 0.0
            yd[k] = (1 - f) * y0 + f * y1
        else:
            if taus_ms[k] == 0:
                out = yhat[k]  # G_d = 1
            else:
                dd = tustin_allpass_den(*SERIES[kind], tau, TS)
                c = dd / dd[0]
                out = c[2] * yhat[k] + c[1] * xh[0] + xh[1] - c[1] * yh[0] - c[2] * yh[1]
            xh, yh = [yhat[k], xh[0]], [out, yh[0]]
            yd[k] = out
    return y_meas + yhat - yd, yhat, yd


def _table(kind, word_bits):
    taus = np.arange(TAU_MAX_MS + 1) / 1000.0
    return allpass_table([tustin_allpass_den(*SERIES[kind], t, TS) for t in taus], word_bits)


def _tau_sequence(rng, n, adaptive):
    if not adaptive:
        return np.full(n, 60)  # thesis 4.8: classical predictor with 0.06 s
    taus, t = [], 0
    while len(taus) < n:  # RTT-like: a few vacant growths, then jumps (Table 4.1, fig. 4.7)
        t = int(rng.integers(40, 150)) if rng.random() < 0.6 else min(t + 20, 200)
        taus += [t] * int(rng.integers(1, 6))
    taus[:3] = [0, 20, 40]  # start like Table 4.1 (tau = 0 exercises the bypass)
    return np.array(taus[:n])


@pytest.mark.parametrize("adaptive", [False, True], ids=["classical", "adaptive"])
@pytest.mark.parametrize("kind", ["exact", "pade", "dfr"])
def test_smith_matches_float(lib, kind, adaptive):
    w = lib.word_bits
    num, den = _zoh_plant()
    s = choose_q(600.0, w, max_frac=w - 1).frac_bits  # y_meas, yhat <= 300: y_fb within +-600
    rng = np.random.default_rng(3)
    n = 600
    duty = _duty_steps(rng, n)
    y_meas_i = np.round(rng.uniform(0, 280, n) * 2.0**s).astype(np.int64)
    taus = _tau_sequence(rng, n, adaptive)
    rep_g = quantisation_report(num, den, w, input_range=255.0, signal_frac=s)
    if kind == "exact":
        table, tq = np.zeros(2, dtype=np.int64), None
        tab_len, tab_frac = 0, 0
    else:
        table, tq = _table(kind, w)
        tab_len, tab_frac = TAU_MAX_MS + 1, tq.frac_bits
    sm = lib.new("smith")
    c_tab = lib.arr(table)  # the predictor keeps a pointer to it: keep it alive
    assert lib.dll.wncs_h_smith_init(sm, KIND[kind], s, 1, rep_g.coef_q.frac_bits, lib.arr(rep_g.num_int),
                                     lib.arr(rep_g.den_int), TS_MS, c_tab, tab_len, 1, tab_frac,
                                     int(taus[0])) == 0
    out = [(lib.sig * n)() for _ in range(3)]
    lib.dll.wncs_h_smith_run(sm, lib.arr(taus, ctypes.c_uint16), lib.arr(y_meas_i),
                             lib.arr(duty, ctypes.c_int16), *out, n)
    yfb_c, yhat_c, yd_c = (np.array(o[:]) * 2.0**-s for o in out)
    yfb_f, yhat_f, yd_f = smith_float(num, den, kind, taus, y_meas_i * 2.0**-s, duty)
    assert np.max(np.abs(yhat_c - yhat_f)) <= rep_g.error_bound  # Ghat alone: the LTI bound holds
    # Tolerance of y_fb = y_meas + yhat - yhat_d (y_meas is exact on both sides).  The Ghat error
    # is e_g = H_e u + N r (H_e = Ghat_q - Ghat, N = 1/A_q, |r| <= LSB/2 the output rounding), and
    # it reaches y_fb through (1 - G_dq); the delay adds its own error E_d:
    #   |e_fb| <= ||(1-G_dq) H_e||_1 255 + ||(1-G_dq) N||_1 LSB/2 + E_d
    #   exact:    G_dq = (1-f) z^-n + f z^-(n+1), E_d = LSB/2 + 2^-(F+1) * 2 |yhat|max (weight rounding)
    #   pade/dfr: G_dq the quantised table all-pass, E_d = quantisation_report(G_d, |yhat|max).error_bound
    # (all LTI worst cases, worst over the taus used).  For the adaptive (time-varying) filter
    # the LTI bound is not rigorous -- switching transients are only heuristically covered by
    # the same l1 norms -- so twice the worst LTI bound is allowed there.
    ymax = rep_g.output_bound + rep_g.error_bound
    lsb = 2.0**-s
    nimp = 2000  # slowest pole |z| < 0.91 here: 0.91^2000 ~ 1e-82, the truncated tail is nil
    imp = np.zeros(nimp)
    imp[0] = 1.0
    b_q, a_q = np.array(rep_g.num_int) * 2.0**-rep_g.coef_q.frac_bits, np.array(rep_g.den_int) * 2.0**-rep_g.coef_q.frac_bits
    h_e = scipy.signal.lfilter(b_q, np.r_[1.0, a_q], imp) - scipy.signal.lfilter(num, den, imp)
    h_n = scipy.signal.lfilter([1.0], np.r_[1.0, a_q], imp)
    worst = 0.0
    for t in sorted(set(int(v) for v in taus)):
        if kind == "exact":
            d = t / TS_MS
            m, f = int(d), d - int(d)
            g = np.zeros(nimp)
            g[m] += 1 - f
            g[m + 1] += f
            e_d = lsb / 2 + 2.0 ** -(w - 1) * 2 * ymax
        elif t == 0:
            g, e_d = imp, 0.0  # bypass: G_d = 1 exactly
        else:
            dd = tustin_allpass_den(*SERIES[kind], t / 1000.0, TS)
            c = tq.to_float(tq.to_int(dd[1:] / dd[0]))
            g = scipy.signal.lfilter([c[1], c[0], 1.0], [1.0, c[0], c[1]], imp)
            e_d = quantisation_report(dd[::-1], dd, w, input_range=ymax, signal_frac=s,
                                      coef_frac=tq.frac_bits).error_bound
        one_minus = imp - g
        bound = (np.sum(np.abs(np.convolve(one_minus, h_e)[:nimp])) * 255
                 + np.sum(np.abs(np.convolve(one_minus, h_n)[:nimp])) * lsb / 2 + e_d)
        worst = max(worst, bound)
    tol = worst * (2.0 if adaptive else 1.0)
    err = np.max(np.abs(yfb_c - yfb_f))
    assert err <= tol, (err, tol)
    # the tolerance is meaningful: below the 2.5 rps encoder step on the Uno, below 1e-3 rps on the Due
    assert tol < (2.5 if w == 16 else 1e-3)
    # and the predictor did something: yhat_d differs from yhat by the delay
    assert np.max(np.abs(yhat_f - yd_f)) > 10.0


def test_smith_tau_change_keeps_state(lib):
    # switching tau must only switch coefficients: the output right after a switch equals
    # the float reference whose history was built with the old coefficients
    w = lib.word_bits
    num, den = _zoh_plant()
    s = choose_q(600.0, w, max_frac=w - 1).frac_bits
    rep = quantisation_report(num, den, w, input_range=255.0, signal_frac=s)
    table, tq = _table("dfr", w)
    taus = np.array([80] * 50 + [120] * 50)
    duty = np.array([255] * 30 + [100] * 70)
    sm = lib.new("smith")
    c_tab = lib.arr(table)  # the predictor keeps a pointer to it: keep it alive
    assert lib.dll.wncs_h_smith_init(sm, 2, s, 1, rep.coef_q.frac_bits, lib.arr(rep.num_int),
                                     lib.arr(rep.den_int), TS_MS, c_tab, TAU_MAX_MS + 1, 1,
                                     tq.frac_bits, 80) == 0
    out = [(lib.sig * 100)() for _ in range(3)]
    lib.dll.wncs_h_smith_run(sm, lib.arr(taus, ctypes.c_uint16), lib.arr(np.zeros(100)),
                             lib.arr(duty, ctypes.c_int16), *out, 100)
    yd_c = np.array(out[2][:]) * 2.0**-s
    _, _, yd_f = smith_float(num, den, "dfr", taus, np.zeros(100), duty)
    _, _, yd_reset = smith_float(num, den, "dfr", taus[50:], np.zeros(50), duty[50:])
    # same as continuing: within 0.5 rps, > 3x the classical dfr bound of
    # test_smith_matches_float (0.14 rps on 16-bit words), far below the 10 rps of a reset
    assert np.max(np.abs(yd_c[50:53] - yd_f[50:53])) < 0.5
    assert np.max(np.abs(yd_f[50:53] - yd_reset[:3])) > 10  # a reset would be far off


def test_smith_rejects_improper_plant(lib):
    sm = lib.new("smith")
    b = lib.arr([5, 100])  # b0 != 0: yhat[k] would need u[k]
    assert lib.dll.wncs_h_smith_init(sm, 0, 5, 1, 15, b, lib.arr([-30000]), TS_MS, None, 0, 1, 0, 0) == -1


# --------------------------------------------------------------------------- saturation
def test_primitives_saturate_and_count(lib):
    d = lib.dll
    d.wncs_sat_events_reset()
    assert d.wncs_h_acc_add(lib.acc_max, 1) == lib.acc_max
    assert d.wncs_h_acc_add(lib.acc_min, -1) == lib.acc_min
    assert d.wncs_h_acc_sub(lib.acc_min, 1) == lib.acc_min
    assert d.wncs_h_acc_sub(lib.acc_max, -1) == lib.acc_max
    assert d.wncs_h_sig_add(lib.sig_max, lib.sig_max) == lib.sig_max
    assert d.wncs_h_sig_sub(lib.sig_min, lib.sig_max) == lib.sig_min
    assert d.wncs_h_sig_from_acc(lib.acc_max, 3) == lib.sig_max
    assert d.wncs_h_sig_from_acc(lib.acc_min, 3) == lib.sig_min
    assert d.wncs_h_shl_sat(lib.acc_max >> 3, 4) == lib.acc_max
    assert d.wncs_h_shl_sat(-(lib.acc_max >> 3), 4) == lib.acc_min
    assert lib.sat_events == 10
    # in range: exact, no event
    assert d.wncs_h_acc_add(lib.acc_max - 1, 1) == lib.acc_max
    assert d.wncs_h_shl_sat(-(lib.acc_max >> 4) - 1, 4) == lib.acc_min
    assert lib.sat_events == 10


def test_rounding_shift_matches_model(lib, ref):
    # round half away from zero, bit-exact with the Python twin's rshift_round (incl. ties, MIN)
    round_shift = ref.wncs_fixed.rshift_round
    rng = np.random.default_rng(5)
    vals = [int(v) for v in rng.integers(lib.acc_min, lib.acc_max, 300, dtype=np.int64)]
    vals += [5, -5, 6, -6, 7, -7, lib.acc_min, lib.acc_max, 0, -1, 1]
    for n in (0, 1, 2, 3, 13, lib.word_bits - 1, 2 * lib.word_bits - 2):
        for v in vals:
            assert lib.dll.wncs_h_rshift_round(v, n) == round_shift(v, n)
    assert [round_shift(v, 1) for v in (5, -5, 3, -3, 1, -1)] == [3, -3, 2, -2, 1, -1]  # ties away from 0


def test_df1_extreme_inputs_saturate_never_wrap(lib, ref):
    w = lib.word_bits
    big = (1 << (w - 1)) - 1
    f = lib.df1([big, big, big], [-big, -big], w - 2)  # gain ~ 2+2+2 in, +2+2 feedback: unstable on purpose
    lib.dll.wncs_sat_events_reset()
    y = lib.df1_run(f, [lib.sig_max] * 50)
    assert np.all(y == lib.sig_max)  # a wrap would show as a negative value
    assert lib.sat_events > 0
    model = ref.wncs_df1.DF1(2, [big, big, big], [-big, -big], w - 2)
    ref.wncs_fixed.sat_events_reset()
    np.testing.assert_array_equal(y, [model.step(lib.sig_max) for _ in range(50)])
    assert ref.wncs_fixed.sat_events_get() == lib.sat_events
    g = lib.df1([big, big, big], [-big, -big], w - 2)
    assert np.all(lib.df1_run(g, [lib.sig_min] * 50) == lib.sig_min)


def test_pi_integral_saturates_never_wraps(lib):
    w = lib.word_bits
    cfg = pi_config(20.0, 5.0, w, 0, mode="none")
    pi = lib.new("pi")
    assert lib.dll.wncs_h_pi_init(pi, *cfg.values()) == 0
    lib.dll.wncs_sat_events_reset()
    steps = 200 if w == 16 else 20
    for _ in range(steps):  # e saturates at the signal limit, I runs into the accumulator limit
        assert lib.dll.wncs_pi_step(pi, lib.sig_max, lib.sig_min) == 255
    assert lib.sat_events >= steps  # e saturates every step (and later I)
    for _ in range(3):  # a wrapped integral would now sit near the negative end
        assert lib.dll.wncs_pi_step(pi, 0, 0) == 255


def test_smith_feedback_saturates(lib):
    w = lib.word_bits
    num, den = _zoh_plant()
    s = choose_q(600.0, w, max_frac=w - 1).frac_bits
    rep = quantisation_report(num, den, w, input_range=255.0, signal_frac=s)
    sm = lib.new("smith")
    assert lib.dll.wncs_h_smith_init(sm, 0, s, 1, rep.coef_q.frac_bits, lib.arr(rep.num_int),
                                     lib.arr(rep.den_int), TS_MS, None, 0, 1, 0, 300) == 0
    for _ in range(10):
        lib.dll.wncs_smith_sent(sm, 255)
        lib.dll.wncs_sat_events_reset()
        assert lib.dll.wncs_smith_feedback(sm, lib.sig_max) == lib.sig_max
    assert lib.sat_events == 1  # yhat > yhat_d (delayed): y_meas + yhat - yhat_d overflowed


# --------------------------------------------------------------------------- cross builds
FORBIDDEN_AVR = re.compile(r"^__\w*(sf|df)\d$|^__(fix|float)\w*$|di\d$|^__\w*sidi\w*$")


@pytest.fixture(scope="module")
def proto_dir(tmp_path_factory):
    """A folder with the generated link protocol header (wncs_node.c includes it)."""
    from wncs.firmware.protocol import render_c

    d = tmp_path_factory.mktemp("proto")
    (d / "wncs_protocol.h").write_text(render_c())
    variants.write_c(d / variants.HEADER)  # and the registry's header, which the runtime includes
    return d


@pytest.mark.toolchain
@pytest.mark.parametrize("src", CROSS)
def test_avr_objects_have_no_float_or_64bit_multiply(src, tmp_path, proto_dir):
    if not (shutil.which("avr-gcc") and shutil.which("avr-nm")):
        pytest.skip("avr-gcc not installed (scripts/setup.sh)")
    obj = tmp_path / (src + ".o")
    cmd = ["avr-gcc", "-mmcu=atmega328p", "-Os", "-std=c99", "-Wall", "-Wextra", "-Werror",
           "-DWNCS_WORD_BITS=16", f"-I{_generated_include(tmp_path / 'generated')}", f"-I{proto_dir}", f"-I{FW}", "-c", str(FW / src), "-o", str(obj)]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    und = subprocess.run(["avr-nm", "-u", str(obj)], capture_output=True, text=True, check=True).stdout.split()
    syms = [s for s in und if s != "U"]
    bad = [s for s in syms if FORBIDDEN_AVR.search(s)]
    assert not bad, f"{src}: float / 64-bit helpers on the AVR: {bad}"
    # the filter and controller multiply 16x16->32 only: wncs_mul's inline hardware multiplies (muls, mulsu;
    # firmware/wncs_fixed.h), no libgcc 32x32 helper
    if src in ("wncs_df1.c", "wncs_pi.c"):
        dis = subprocess.run(["avr-objdump", "-d", str(obj)], capture_output=True, text=True, check=True).stdout
        assert "__mulsi3" not in syms and "\tmuls\t" in dis and "\tmulsu\t" in dis


@pytest.mark.toolchain
def test_avr_setpoint_profile_calls_no_division(tmp_path, proto_dir):
    """The setpoint profile (wncs_setpoint_at, wncs_urem32) calls no division helper on the ATmega328P,
    which has no divide instruction; the node's other functions still do (duty -> Q12)."""
    if not (shutil.which("avr-gcc") and shutil.which("avr-objdump")):
        pytest.skip("avr-gcc not installed (scripts/setup.sh)")
    obj = tmp_path / "wncs_node.o"
    subprocess.run(["avr-gcc", "-mmcu=atmega328p", "-Os", "-std=c99", "-ffunction-sections", "-DWNCS_WORD_BITS=16",
                    f"-I{proto_dir}", f"-I{FW}", "-c", str(FW / "wncs_node.c"), "-o", str(obj)], check=True)
    dump = subprocess.run(["avr-objdump", "-dr", str(obj)], capture_output=True, text=True, check=True).stdout
    sections = dict(re.findall(r"Disassembly of section \.text\.(\w+):\n(.*?)(?=Disassembly of section|\Z)", dump, re.S))
    div = re.compile(r"__u?divmod[hsq]i4")
    for fn in ("wncs_setpoint_at", "wncs_urem32"):
        assert fn in sections, sorted(sections)
        assert not div.search(sections[fn]), f"{fn} calls a division helper"
    assert div.search(sections["wncs_duty_q12"])  # the check sees a division where there is one


def test_forbidden_pattern_catches_float_helpers():
    for s in ("__addsf3", "__mulsf3", "__divsf3", "__fixsfsi", "__floatsisf", "__muldi3", "__umulsidi3",
              "__mulsidi3", "__divdi3", "__adddf3"):
        assert FORBIDDEN_AVR.search(s), s
    for s in ("__mulhisi3", "__umulhisi3", "__udivmodsi4", "__udivmodhi4", "__do_copy_data", "wncs_df1_step"):
        assert not FORBIDDEN_AVR.search(s), s


@pytest.mark.toolchain
@pytest.mark.parametrize("src", CROSS)
def test_arm_objects_build_without_float(src, tmp_path, proto_dir):
    if not shutil.which("arm-none-eabi-gcc"):
        pytest.skip("arm-none-eabi-gcc not installed (scripts/setup.sh)")
    obj = tmp_path / (src + ".o")
    cmd = ["arm-none-eabi-gcc", "-mcpu=cortex-m3", "-mthumb", "-Os", "-std=c99", "-Wall", "-Wextra", "-Werror",
           "-DWNCS_WORD_BITS=32", f"-I{_generated_include(tmp_path / 'generated')}", f"-I{proto_dir}", f"-I{FW}", "-c", str(FW / src), "-o", str(obj)]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    nm = shutil.which("arm-none-eabi-nm")
    if nm:
        und = subprocess.run([nm, "-u", str(obj)], capture_output=True, text=True, check=True).stdout
        assert not re.search(r"__aeabi_[fd]\w+|__\w*(sf|df)\d\b", und), und


# --------------------------------------------------------------------------- freshness gate across 2^32


class _Fresh(ctypes.Structure):
    _fields_ = [("sent", ctypes.c_uint32), ("floor", ctypes.c_uint32), ("max_age", ctypes.c_uint8),
                ("last_verdict", ctypes.c_uint8)]


@pytest.mark.parametrize("start", [0, 1000, (1 << 30) - 200, (1 << 31) - 200, (1 << 32) - 300])
def test_fresh_gate_of_the_micropython_plant_is_the_c_one_across_the_32_bit_wrap(lib, ref, start):
    """The MicroPython plant's freshness gate (wncs_node.PlantNode.fresh_*) keeps the C's two uint32_t counters
    as 16-bit halves: the same verdicts, floors and answered indices as firmware/wncs_fresh.c over 3,000 random
    sends, answers (mostly to the last 10 samples, else to the last 300, so that too old and not yet sent
    occur) and failsafe stops,
    starting below and at 2^30 (the 31-bit VM's small-int limit), 2^31 and 2^32 (the C's wrap)."""
    d = lib.dll
    d.wncs_fresh_init.argtypes = [ctypes.POINTER(_Fresh), ctypes.c_uint8]
    d.wncs_fresh_accept.argtypes = [ctypes.POINTER(_Fresh), ctypes.c_uint8]
    d.wncs_fresh_accept.restype = ctypes.c_uint8
    d.wncs_fresh_find.argtypes = [ctypes.POINTER(_Fresh), ctypes.c_uint8, ctypes.POINTER(ctypes.c_uint32)]
    d.wncs_fresh_find.restype = ctypes.c_uint8
    d.wncs_fresh_sent.argtypes = d.wncs_fresh_stop.argtypes = [ctypes.POINTER(_Fresh)]
    age = 6
    f = _Fresh()
    d.wncs_fresh_init(ctypes.byref(f), age)
    f.sent = f.floor = start & 0xFFFFFFFF

    class _D:
        ANSWER_MAX_AGE = age

    p = object.__new__(ref.wncs_node.PlantNode)
    p.d = _D()
    p.sent_hi, p.sent_lo = start >> 16 & 0xFFFF, start & 0xFFFF
    p.floor_hi, p.floor_lo = p.sent_hi, p.sent_lo
    p.k_hi = p.k_lo = 0
    rng = np.random.default_rng(start & 0xFFFF)
    applied = 0
    for _ in range(3000):
        op = rng.random()
        if op < 0.45:
            d.wncs_fresh_sent(ctypes.byref(f))
            p.sent_lo += 1
            if p.sent_lo > 0xFFFF:
                p.sent_lo, p.sent_hi = 0, (p.sent_hi + 1) & 0xFFFF
        elif op < 0.97:
            back = rng.integers(0, 10) if rng.random() < 0.7 else rng.integers(0, 300)   # mostly recent
            answer = int((f.sent - 1 - back) & 0xFF)
            k = ctypes.c_uint32(0)
            v = d.wncs_fresh_find(ctypes.byref(f), answer, ctypes.byref(k))
            found = p.fresh_find(answer)
            assert (found > 0) == (v in (0, 3)), (f.sent, answer, v)
            if found > 0:
                assert (p.k_hi << 16 | p.k_lo) == k.value
            a = d.wncs_fresh_accept(ctypes.byref(f), answer)
            assert p.fresh_accept(answer) == a
            applied += a
        else:   # a failsafe stop: only answers to samples sent from now on
            d.wncs_fresh_stop(ctypes.byref(f))
            p.floor_hi, p.floor_lo = p.sent_hi, p.sent_lo
        assert (p.sent_hi << 16 | p.sent_lo) == f.sent and (p.floor_hi << 16 | p.floor_lo) == f.floor
        assert max(p.sent_hi, p.sent_lo, p.floor_hi, p.floor_lo) <= 0xFFFF   # small ints on a 31-bit VM
    assert applied > 300
