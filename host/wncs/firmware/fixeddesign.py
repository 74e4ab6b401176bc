"""The design in fixed point: every integer a target needs, computed from the design (no templates).

The second stage of generation, after :mod:`wncs.firmware.request`: :func:`fixed_design` takes a
design and a resolved request and chooses every Q format and integer the generated code carries
(:mod:`wncs.firmware.fixedpoint` chooses the formats from the value ranges), the tables of the
adaptive predictor and the exact delay, the division-free constants of the 16-bit boards, and the
quantisation report. It renders nothing: the C and MicroPython renderers take its result as it is.
:func:`check_design` runs it for every loop variant, so ``wncs design`` refuses a design that
``gen-firmware`` would.

Units. The design is in the thesis model's units: PWM counts of an 8-bit duty (0..255) in, rps out.
A board with more PWM resolution (the Due's 12 bits) runs its controller in its own counts: gains,
limits and the model's input gain are scaled by ``s = pwm_max / 255`` here, so the hot path never
rescales. On the link the duty travels as a Q12 fraction of full scale (0..4095), so any controller
board drives any plant board.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wncs import abi
from wncs.abi import Group
from wncs.design import delay as delay_mod
from wncs.design.guard import guard_of_design
from wncs.design.pipeline import overrun_fraction, pot_full_rps
from wncs.errors import WncsError
from wncs.firmware.boards import load_board
from wncs.firmware.linkrate import MAX_ERROR as LINK_MAX_ERROR
from wncs.firmware.linkrate import good_rates, link_rate_problem, uart_rate
from wncs.firmware.fixedpoint import (QFormat, allpass_table, allpass_three_term_bound, choose_q, pi_config,
                                      quantisation_report, quantise_coeffs)
from wncs.firmware.profilecost import profile_cost
from wncs.firmware.request import GenOptions, Resolved, resolve_options
from wncs.registry import (
    DUTY_Q12_MAX,
    FIRMWARE_CONTROLLERS,
    FIRMWARE_DELAY_MODELS,
    MODEL_FULL_SCALE,
    SMITH_RING,
    TABLE_MAX_MS,
    AntiWindup,
    BoardKind,
    DelayModel,
    Discretisation,
    Role,
    SetpointSource,
)

__all__ = [
    "WATCHDOG_MS",
    "FixedDesign",
    "fixed_design",
    "check_design",
    "duty_q12_split",
    "speed_whole_multiple",
    "exact_split",
    "exact_weights",
    "small_int_bounds",
]


def exact_weights(ts_ms: int, word_bits: int) -> list[int]:
    """Interpolation weights of the exact delay for every remainder (no division per frame).

    ``wncs_smith_set_tau`` (firmware/wncs_smith.c) splits tau into n = tau div Ts whole samples and
    rem = tau mod Ts ms and weighs the two ring entries with f = round(rem 2^F / Ts), F = word_bits - 2,
    computed as ((rem << F) + Ts div 2) div Ts. This is that integer for rem = 0 .. Ts-1, computed
    exactly (Python integers), so the table the generated runtime indexes by rem gives the very same f
    as the division it replaces (tests/firmware/test_project.py compares them with the C division).

    Parameters
    ----------
    ts_ms : int
        Sampling period Ts, ms (1..255).
    word_bits : int
        16 or 32.
    """
    frac = word_bits - 2
    return [((r << frac) + ts_ms // 2) // ts_ms for r in range(ts_ms)]


def exact_split(ts_ms: int, tau_max_ms: int) -> tuple[int, int]:
    """Reciprocal (M, S) with (tau M) >> S == tau div Ts for every 0 <= tau <= tau_max_ms.

    The exact delay's split of tau into whole samples without a division on the per-frame path
    : M < 2^16 so that tau M is a 16x16->32 product on AVR. The smallest S is taken,
    M = ceil(2^S / Ts), and the identity is checked for every tau of the range (at most 65,536 values).

    Raises
    ------
    WncsError
        If no S <= 31 gives an exact 16-bit reciprocal (not reached for 1 <= Ts <= 255 and a 16-bit tau).
    """
    taus = np.arange(tau_max_ms + 1, dtype=np.uint64)
    for shift in range(32):
        m = -(-(1 << shift) // ts_ms)
        if m >= 1 << 16:
            break
        if np.array_equal((taus * np.uint64(m)) >> np.uint64(shift), taus // np.uint64(ts_ms)):
            return m, shift
    raise WncsError(f"no exact 16-bit reciprocal of Ts = {ts_ms} ms for tau <= {tau_max_ms} ms")


def speed_whole_multiple(rpc_int: int, rpc_frac: int, sig_frac: int, word_bits: int) -> int | None:
    """Speed per encoder count as a whole number of signal LSBs, where that is exact (16-bit boards).

    The runtime's speed is ``sat(round(counts * rpc / 2^s))`` with ``s = rpc_frac - sig_frac``
    (``wncs_speed_from_counts``). When ``rpc`` is a whole multiple of ``2^s`` the rounding shift is
    exact and the speed is ``min(counts * (rpc >> s), SIG_MAX)``: one 16-bit product and a compare on
    AVR (the thesis motor: 20480 = 80 * 2^8). Checked here for every count 0..SIG_MAX against the
    general form.

    Returns
    -------
    int or None
        ``rpc >> s`` (signal LSBs per count), or None where the general form stays (32-bit words, s
        outside 0..14, or rpc not a positive whole multiple of 2^s).
    """
    s = int(rpc_frac) - int(sig_frac)
    rpc = int(rpc_int)
    if int(word_bits) != 16 or not 0 <= s < 15 or rpc <= 0 or rpc % (1 << s):
        return None
    whole = rpc >> s
    sig_max = (1 << 15) - 1
    counts = np.arange(sig_max + 1, dtype=np.int64)
    prod = counts * rpc
    general = np.minimum((prod + ((1 << s) >> 1)) >> s, sig_max)  # round half away: counts, rpc >= 0
    if not np.array_equal(general, np.minimum(counts * whole, sig_max)):
        return None
    return whole


def duty_q12_split(pwm_full: int, q12_max: int = None) -> tuple[int, int, int] | None:
    """Constants of a division-free ``round(duty * q12_max / pwm_full)`` for 16-bit boards.

    With ``q12_max = A pwm_full + B`` (``0 <= B < pwm_full``) and ``h = pwm_full // 2``,
    ``(duty q12_max + h) // pwm_full = A duty + (B duty + h) // pwm_full`` exactly; the last
    quotient has ``B duty + h < pwm_full^2``, and is ``((B duty + h) M) >> 16`` for a multiplier
    ``M`` searched near ``2^16 / pwm_full`` and *checked for every duty 0..pwm_full*
    against the division (a 16x16->32 product and a shift by a constant: byte moves on AVR).

    Returns
    -------
    (A, B, M) or None
        None if no 16-bit ``M`` is exact or ``B duty + h`` leaves 16 bits (then the C keeps the division).
    """
    q12_max = DUTY_Q12_MAX if q12_max is None else q12_max
    p = int(pwm_full)
    if p <= 0:
        return None
    a, b, h = q12_max // p, q12_max % p, p // 2
    if b * p + h >= 1 << 16:
        return None
    m0 = max(1, (1 << 16) // p - 1)
    for m in range(m0, min(m0 + 256, 1 << 16)):
        if all(a * d + (((b * d + h) * m) >> 16) == (d * q12_max + h) // p for d in range(p + 1)):
            return a, b, m
    return None


#: Hardware watchdog timeout (ms), armed by the board layer of the roles that drive the motor
#: (``Role.motor``). A healthy loop() returns within a few ms (the longest blocking
#: step is the Uno's SoftwareSerial log line, 13 ms for a header line); 250 ms is one of the AVR's
#: fixed timeouts (WDTO_250MS) and 64 ticks of the SAM3X WDT's 256 Hz clock, so both boards reset a
#: hung sketch (PWM pins back to inputs: motor off) within 250 ms (+-10 % oscillator tolerance).
WATCHDOG_MS = 250

@dataclass(frozen=True)
class FixedDesign:
    """A design in fixed point for one node: the design ABI's values, and what they stand for.

    Attributes
    ----------
    values : dict
        ABI name -> int, or tuple of int for an array (:data:`wncs.abi.PARAMS`), validated with
        :func:`wncs.abi.validate`.
    groups : tuple of wncs.abi.Group
        The ABI groups this node carries (NODE; PI for a loop role; SMITH and TABLE or EXACT for a
        predictor).
    origin : dict
        ABI name -> the float or rule it stands for, one short phrase (the renderers' comments).
    sig_q : QFormat
        The signal format (speeds in rps, duties in board counts).
    scale : float
        Board PWM counts per design count (``pwm_full / 255``).
    floats : dict
        The float values the renderers quote in prose (PI gains in board counts, the plant model).
    delay_kind : DelayModel or None
        The predictor's delay realisation.
    report_lines : tuple of str
        The quantisation report.
    """

    values: dict
    groups: tuple
    origin: dict
    sig_q: QFormat
    scale: float
    floats: dict
    delay_kind: DelayModel | None
    report_lines: tuple

    @property
    def report_text(self) -> str:
        """The quantisation report (``wncs-report.txt``, ``gen-firmware --report``)."""
        return "\n".join(self.report_lines) + "\n"

    def has(self, group: Group) -> bool:
        """Whether the node carries the ABI group ``group``."""
        return group in self.groups

    def view(self) -> dict:
        """The emulator's view of the values (the manifest's ``design_abi``): version, groups, every scalar and
        each array's length."""
        scalars = {k: x for k, x in self.values.items() if not abi.param(k).is_array}
        arrays = {k: len(x) for k, x in self.values.items() if abi.param(k).is_array}
        return {"version": abi.ABI_VERSION, "groups": [str(g) for g in self.groups], "values": scalars,
                "arrays": arrays}


def small_int_bounds(v: dict, ms_period: int) -> list[tuple[str, int]]:
    """The largest magnitude of every intermediate a MicroPython node computes outside viper code.

    On a 31-bit small-int VM (rp2, esp32) an int past 2^30 - 1 is a heap object: these bounds, from the
    design's values ``v`` (the ABI's, 16-bit profile) and the board's ``ticks_ms`` period, prove that
    none is. Signals are saturated to the word (|s| <= 2^(W-1)). The PI and DF-I steps run in viper's
    32-bit machine words, where their int32 sums saturate before they could wrap (wncs_fixed).
    """
    sig = 1 << (int(v["word_bits"]) - 1)
    out = [
        ("speed: rpc x counts (counts clamped to the signal range)", abs(v["rpc"]) * (sig - 1)),
        ("log: signal x 100", sig * 100),
        ("link duty: duty x 4095 + pwm_full / 2", v["pwm_full"] * DUTY_Q12_MAX + v["pwm_full"] // 2),
        ("pot setpoint: q10 x pot_full + 511", 1023 * v["pot_full"] + 511),
        ("serial setpoint: whole rps digits (< 10^6), then min(rps 2^sig_frac, pot_full)", max(999999, v["pot_full"])),
        ("clock: millis() and its differences, modulo the ticks_ms period", ms_period - 1),
        ("controller: the next frame's due time, low 16 bits + Ts x 256", 0xFFFF + v["ts_ms"] * 256),
    ]
    if v["has_smith"]:
        duty = max(abs(v["pi_u_min"]), abs(v["pi_u_max"]))
        out += [("predictor: y + yhat - yhat_d", 3 * sig),
                ("predictor: the duty sent, x 2^sig_frac", duty << v["sig_frac"])]
        if "smith_weights" in v:
            out.append(("predictor: (2^(W-2) - w) y0 + w y1 (linear interpolation)", (1 << (int(v["word_bits"]) - 2)) * sig))
    return out


def _small_int_proof(v: dict, board) -> list[str]:
    """The report's lines of :func:`small_int_bounds`; a WncsError naming the first bound past the small ints."""
    bits = int(board["micropython"]["small_int_bits"])
    top = (1 << (bits - 1)) - 1
    bounds = small_int_bounds(v, int(board["micropython"]["ms_period"]))
    for what, b in bounds:
        if b > top:
            raise WncsError(f"the {board.name} node's {what} reaches {b}, past the {bits}-bit small ints (2^{bits - 1} - 1):"
                            " it would allocate on every step; reduce the design's ranges (speeds, slots, duty limits)")
    worst = max(b for _, b in bounds)
    return [f"MicroPython {bits}-bit small ints (|v| <= 2^{bits - 1} - 1 = {top}), proven for every intermediate outside viper "
            f"(largest {worst} = 2^{math.log2(worst):.1f}):"] + [f"  {what}: <= {b}" for what, b in bounds] + [
            f"  PI and DF-I steps: int32 in viper machine words, every sum saturating before it could wrap"]


def fixed_design(design: dict, res: Resolved) -> FixedDesign:
    """Choose every Q format and integer a node needs: the design ABI's values for this request.

    Raises
    ------
    WncsError
        A value the targets cannot carry (a sampling time the timer cannot run, a gain or model that
        does not fit the words, a failsafe out of range): one line naming it.
    """
    board = res.board
    word = board.word_bits
    pwm_max = board.pwm_max
    s = pwm_max / MODEL_FULL_SCALE
    ts = float(design["ts"])
    ts_ms = int(round(ts * 1000))
    lo, hi = abi.param("ts_ms").lo, abi.param("ts_ms").hi
    if abs(ts_ms - ts * 1000) > 1e-6 or not lo <= ts_ms <= hi:
        raise WncsError(f"design ts = {ts} s: the firmware needs a whole number of milliseconds between {lo} and {hi}")
    abi.check_text("project", design.get("project") or "unnamed")
    c = design["controller"]
    pd = design["plant_discrete"]
    abi.check_text("plant_method", pd.get("method", Discretisation.ZOH))
    b = [float(x) for x in pd["num"]]
    a = [float(x) for x in pd["den"]]
    if abs(b[0]) > 1e-12:
        raise WncsError("the discrete plant model must be strictly proper (b0 = 0), as a ZOH model is; use discretization = \"zoh\"")
    dc = sum(b) / sum(a)
    y_full = abs(dc) * c["u_max"]
    profile = design["setpoint"]["profile"]
    pot_full = pot_full_rps(design)   # the design's (the thesis's 0..200 rps range, 3.10, for its motor)
    r_max = max(max(abs(p[1]) for p in profile), pot_full)
    # signals hold speeds (and their differences, x2) and board duties (the model input)
    sig_range = max(2 * y_full, 2 * r_max, pwm_max + 1)
    sig_q = choose_q(sig_range, word)
    rps_per_count = float(design["sensor"]["rps_per_count"])
    rpc_ints, rpc_q = quantise_coeffs([rps_per_count], word)
    rpc = int(rpc_ints[0])
    split = duty_q12_split(pwm_max) if word == 16 else None
    sp = res.setpoint or SetpointSource.PROFILE
    guard = guard_of_design(design)  # derived here from the model, never read from the file
    v = {
        "word_bits": word,
        "ts_ms": ts_ms,
        "sig_frac": sig_q.frac_bits,
        "rpc": rpc,
        "rpc_frac": rpc_q.frac_bits,
        "rpc_whole": speed_whole_multiple(rpc, rpc_q.frac_bits, sig_q.frac_bits, word) or 0,
        "slots": int(design["sensor"]["slots"]),
        "pwm_full": pwm_max,
        "duty_q12_a": split[0] if split else 0,
        "duty_q12_b": split[1] if split else 0,
        "duty_q12_m": split[2] if split else 0,
        "link_baud": int(design["link"]["baud"]),
        "missed_frames_stop": int(design["link"]["missed_frames_stop"]),
        # a design written before link.overdue_s: the default, Ts/2 (wncs.design.pipeline._link)
        "overdue_ms": int(design["link"].get("overdue_ms", ts_ms // 2)),
        "rtt_max_ms": TABLE_MAX_MS,
        "answer_max_age": -(-TABLE_MAX_MS // ts_ms),
        "watchdog_ms": WATCHDOG_MS,
        "overrun_us": max(1, int(round(float(overrun_fraction(design)) * ts_ms * 1000))),
        "guard_duty_q12": min(DUTY_Q12_MAX, math.ceil(guard.duty_min * DUTY_Q12_MAX / MODEL_FULL_SCALE - 1e-9)),
        "guard_still_ms": int(round(guard.still_s * 1000)),
        "guard_over_counts": min(65534, guard.over_counts),
        "guard_over_samples": guard.over_samples,
        "guard_edge_us": min(65535, int(math.floor(guard.edge_min_s * 1e6))),
        "pot_full": int(sig_q.to_int(pot_full)),
        "setpoint_source": list(SetpointSource).index(sp),
        "profile_len": len(profile),
        "profile_ms": tuple(int(round(t * 1000)) for t, _ in profile),
        "profile_sig": tuple(int(sig_q.to_int(r)) for _, r in profile),
        "has_pi": 0,
        "has_smith": 0,
        "adaptive": 0,
    }
    origin = {
        "ts_ms": f"{ts:g} s",
        "rpc": f"{rps_per_count:g} rps per count",
        "pot_full": f"{pot_full:g} rps",
        "setpoint_source": str(sp),
        "profile_sig": ", ".join(f"{r:g}" for _, r in profile) + " rps",
        "link_baud": f"{v['link_baud']} baud",
        "missed_frames_stop": f"{v['missed_frames_stop'] * ts:g} s",
    }
    floats: dict = {"rps_per_count": rps_per_count, "pot_full_rps": pot_full}
    groups = [Group.NODE]
    report = [f"wncs quantisation report  board={board.name} ({word}-bit words)  role={res.role}",
              f"signals (rps, board PWM counts): {sig_q}, resolution {sig_q.resolution:.3g}, range +-{sig_q.max_value:.6g}",
              f"encoder: {rps_per_count:g} rps/count -> {rpc} in {rpc_q} (error {abs(rpc_q.to_float(rpc) - rps_per_count):.3g} rps/count)",
              guard.summary()]
    if res.role.link:
        rate = uart_rate(board, v["link_baud"])
        line = (f"link: {v['link_baud']} baud 8N1; this board's UART makes {rate.actual:.1f} ({rate.setting}), "
                f"{100 * rate.error:+.2f} %")
        if abs(rate.error) > LINK_MAX_ERROR:
            good = ", ".join(f"{g.baud} ({100 * g.error:+.2f} %)" for g in good_rates(board)[:3])
            line += f"; NOTE: above the {100 * LINK_MAX_ERROR:g} % an HC-05 link should keep: {good} are within it"
        report.append(line)
    kind = None
    if res.controller is not None:
        # PI, in board counts: gains and limits scaled by s
        groups.append(Group.PI)
        kp, ki_ts = float(c["kp"]) * s, float(c["ki_ts"]) * s

        def pi_at(word_bits, sig_frac):
            return pi_config(kp, ki_ts, word_bits, sig_frac, u_min=c["u_min"] * s, u_max=c["u_max"] * s,
                             mode=c["anti_windup"], integral_threshold=c["integral_threshold"] * s,
                             backcalc_gain=c["backcalc_gain"])

        pic = pi_at(word, sig_q.frac_bits)
        v["has_pi"] = 1
        v.update({f"pi_{k}": int(x) for k, x in pic.items()})
        floats.update({"kp": kp, "ki_ts": ki_ts, "kb": float(c["backcalc_gain"])})
        origin.update({"pi_kp": f"{kp:.6g}", "pi_ki_ts": f"{ki_ts:.6g}", "pi_kb": f"{float(c['backcalc_gain']):.6g}",
                       "pi_mode": str(AntiWindup(c["anti_windup"]))})
        report.append(
            f"PI: kp = {kp:.6g} -> {pic['kp']}/2^{pic['kp_frac']} (error {abs(pic['kp'] / 2 ** pic['kp_frac'] - kp):.3g}),"
            f" ki*Ts = {ki_ts:.6g} -> {pic['ki_ts']}/2^{pic['ki_frac']} (error {abs(pic['ki_ts'] / 2 ** pic['ki_frac'] - ki_ts):.3g}),"
            f" integral in {pic['i_frac']} fractional bits, limits {pic['u_min']}..{pic['u_max']} board counts"
        )
    if res.controller is not None and res.controller.predictor:
        # the predictor's model Ghat(z) in board counts: input gain / s
        groups.append(Group.SMITH)
        bs = [x / s for x in b]
        ints, q = quantise_coeffs(bs + a[1:], word)
        n = len(a) - 1
        kind = res.delay_model
        tau = res.delay if res.controller.fixed_delay else float(design["delay"]["tau"])
        v.update({"has_smith": 1, "adaptive": int(res.controller.adaptive), "smith_kind": kind.c_id,
                  "plant_order": n, "plant_frac": q.frac_bits, "plant_b": tuple(int(x) for x in ints[: n + 1]),
                  "plant_a": tuple(int(x) for x in ints[n + 1:]), "tau_ms": int(round(tau * 1000))})
        floats.update({"plant_b": bs, "plant_a": a[1:]})
        origin.update({"smith_kind": str(kind), "tau_ms": ("initial delay (adaptive: replaced by the RTT estimate)"
                                                           if res.controller.adaptive else "fixed delay (classical)")})
        qr = quantisation_report(bs, a, word, (0.0, float(pwm_max)), signal_frac=sig_q.frac_bits)
        report.append("plant model Ghat(z) (board counts -> rps):")
        report += ["  " + line for line in qr.lines()]
        if kind.series:
            groups.append(Group.TABLE)
            dens = [delay_mod.discrete(kind, ms / 1000.0, ts)[1] for ms in range(TABLE_MAX_MS + 1)]
            dens = [np.pad(np.asarray(d, float), (0, 3 - len(d))) for d in dens]
            tab, tq = allpass_table(dens, word)
            v.update({"table_len": TABLE_MAX_MS + 1, "table_step_ms": 1, "table_frac": tq.frac_bits,
                      "delay_table": tuple(int(x) for x in tab), "delay_3term": 0})
            errs = np.abs(tq.to_float(tab) - np.concatenate([d[1:] / d[0] for d in dens]))
            report.append(
                f"delay model {kind}: {TABLE_MAX_MS + 1}-entry table (tau 0..{TABLE_MAX_MS} ms, 1 ms steps), {tq},"
                f" {2 * (TABLE_MAX_MS + 1) * word // 8} bytes of flash, max coefficient error {float(errs.max()):.3g}"
            )
            # the all-pass in 3 terms (16-bit words): exact when no partial sum can saturate, from the plant
            # model's output bound (its input is a duty within the PI's limits) and the saturated output
            u_in = max(float(pwm_max), abs(c["u_min"] * s), abs(c["u_max"] * s))  # the duties Ghat is fed (PI limits)
            qx = quantisation_report(bs, a, word, u_in, signal_frac=sig_q.frac_bits, coef_frac=q.frac_bits)
            if word == 16 and qx.stable_q:
                x_max = math.ceil((qx.output_bound + qx.error_bound) * 2.0 ** sig_q.frac_bits * (1 + 1e-9)) + 1
                bound = allpass_three_term_bound(tab, tq.frac_bits, x_max, word)
                v["delay_3term"] = int(bound is not None)
                if bound is not None:
                    origin["delay_3term"] = f"every partial sum <= {bound} < 2^31"
                report.append(
                    f"  all-pass in 3 terms c2 (x - y2) + c1 (x1 - y1) + 2^{tq.frac_bits} x2: "
                    + (f"exact (|x| <= {x_max}, |y| <= 2^15: every partial sum <= {bound} < 2^31)" if bound is not None
                       else f"not proven (|x| <= {x_max}): the 5-product saturating sum is kept"))
        else:
            groups.append(Group.EXACT)
            m, sh = exact_split(ts_ms, (SMITH_RING - 1) * ts_ms - 1)
            v.update({"smith_recip_m": m, "smith_recip_s": sh, "smith_weights": tuple(exact_weights(ts_ms, word))})
            report.append(f"delay model {kind}: ring buffer of {SMITH_RING} samples "
                          f"(tau <= {(SMITH_RING - 1) * ts_ms - 1} ms), linear interpolation")
    abi.validate(v, f"the design for the {board.name} {res.role}")
    if board.kind is BoardKind.MICROPYTHON:
        report += _small_int_proof(v, board)
        if v["has_pi"] and word != 32:   # what the profile costs against the Due's 32-bit words, on the loop
            ref = pi_at(32, choose_q(sig_range, 32).frac_bits)
            report.append(profile_cost(word, pic, ref, [x / s for x in b], a, profile, ts).line())
    return FixedDesign(values=v, groups=tuple(groups), origin=origin, sig_q=sig_q, scale=s, floats=floats,
                       delay_kind=kind, report_lines=tuple(report))


def check_design(design: dict, boards=("due", "uno")) -> None:
    """Choose the fixed-point formats of every loop variant on the shipped boards, or raise.

    ``wncs design`` calls this before it writes ``design.json``, so a design that
    ``gen-firmware`` would refuse (a sampling time the timer cannot run, a gain or
    model that does not fit the words) is refused at design time, with the same
    one-line error. Boards whose UART cannot run the design's link baud are
    skipped (that is a choice of board, not a fault of the design): too fast for it, or more than
    :data:`wncs.firmware.linkrate.REFUSE_ERROR` off.
    """
    pi, smith, adaptive = FIRMWARE_CONTROLLERS
    exact, pade, dfr = FIRMWARE_DELAY_MODELS
    # every distinct fixed-point structure once (a classical predictor's tables are the adaptive one's)
    variants = [(Role.PLANT, None, None), (Role.WIRED, None, None), (Role.CONTROLLER, pi, None),
                (Role.CONTROLLER, smith, exact), (Role.CONTROLLER, adaptive, dfr),
                (Role.CONTROLLER, adaptive, pade), (Role.CONTROLLER, adaptive, exact)]
    checked = 0
    for name in boards:
        board = load_board(name)
        if link_rate_problem(board, int(design["link"]["baud"])):
            continue
        for role, ctl, dm in variants:
            fixed_design(design, resolve_options(design, GenOptions(board=name, role=role, controller=ctl,
                                                                     delay_model=dm)))
        checked += 1
    if not checked:
        raise WncsError(f"no shipped board ({', '.join(boards)}) can run the link: "
                        + link_rate_problem(load_board(boards[0]), int(design["link"]["baud"])))
