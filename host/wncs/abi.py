"""The design ABI: one typed declaration of every value that crosses from a design to a target.

A design (``design.json``) is floats in engineering units; a target (a C board, a MicroPython
board, the host emulator) runs integers. What crosses between the two is declared here, once,
in the spirit of the link protocol (:mod:`wncs.firmware.protocol`): each :class:`Param` has a
name, a type, a unit or Q format, a range and a line of documentation, and belongs to a
:class:`Group` that is present for some node variants only. From this table

* :func:`validate` checks a set of values (one place for Ts and every other shared constant;
  the generator calls it before it renders anything, ``wncs design`` uses the same limits);
* :mod:`wncs.firmware.render_c` renders ``include/wncs_design.h`` (a ``#define`` or a ``static
  const`` array per value, then ``_Static_assert`` of every range and of :data:`ABI_VERSION`) and
  the compile-time constants ``lib/wncs/wncs_consts.h``;
* :mod:`wncs.firmware.render_mpy` renders the MicroPython ``wncs_design.py`` (the same names
  without the ``WNCS_`` prefix);
* :mod:`wncs.firmware.manifest` writes the emulator's view (``design_abi`` of
  ``wncs-project.json``: the version and every scalar), which the emulator checks before it
  builds a node.

A generated project states the ABI version it was built for in all three; a runtime or an
emulator of another version refuses it with one line. Bump :data:`ABI_VERSION` whenever a value
is added, removed, renamed, or changes type, unit or meaning.

Ranges are integers or small expressions over other values of the same set (``"ts_ms - 1"``):
names, integer literals, ``+ - *`` and parentheses, evaluated here in Python and rendered into C
by the C renderer, so both check the same bound. ``sig`` and ``coef`` are the word-size types
of the runtime (``wncs_sig_t``, ``wncs_coef_t``: 16 bits on the Uno, 32 on the Due): their
default range is the type's.

Strings that reach generated text are typed too (:class:`Text`): a label with a character set
and a length limit, or an enum of the registry.

This module imports nothing from wncs but the foundations (:mod:`wncs.errors`,
:mod:`wncs.registry`): every stage may use it.
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from enum import StrEnum
from typing import Iterable, Mapping

from wncs.errors import WncsError
from wncs.registry import (
    FIRMWARE_DELAY_MODELS,
    MODEL_FULL_SCALE,
    TABLE_MAX_MS,
    AntiWindup,
    Discretisation,
    SetpointSource,
)

__all__ = [
    "ABI_VERSION",
    "CTYPES",
    "Group",
    "Param",
    "Text",
    "PARAMS",
    "TEXTS",
    "param",
    "params",
    "text",
    "groups_of",
    "type_range",
    "evaluate",
    "bounds",
    "validate",
    "describe",
    "check_text",
    "DF1_MAX_ORDER",
]

#: Version of this declaration. A generated project carries it (``WNCS_DESIGN_ABI_VERSION``,
#: ``ABI_VERSION``, the manifest's ``design_abi.version``); the runtime and the emulator refuse
#: another. Bump it with any change to :data:`PARAMS` or :data:`TEXTS`.
ABI_VERSION = 3

#: The largest order of the runtime's Direct-Form-I filter (C ``WNCS_DF1_MAX_ORDER``).
DF1_MAX_ORDER = 4

#: Integer C types of the ABI: (bits, signed). ``sig`` and ``coef`` take the board's word size.
CTYPES = {
    "uint8_t": (8, False),
    "uint16_t": (16, False),
    "uint32_t": (32, False),
    "int16_t": (16, True),
    "int32_t": (32, True),
    "sig": (None, True),
    "coef": (None, True),
}


class Group(StrEnum):
    """Which node variants carry a value."""

    NODE = "node"            # every role
    PI = "pi"                # a loop role (controller, wired): the PI
    SMITH = "smith"          # a controller with a Smith predictor
    TABLE = "delay_table"    # the predictor's delay is a Pade/DFR all-pass table
    EXACT = "delay_exact"    # the predictor's delay is the exact ring buffer


@dataclass(frozen=True)
class Param:
    """One integer value (or array of integers) of the ABI.

    Parameters
    ----------
    name : str
        Lower-case identifier. C: ``WNCS_<NAME>`` (a scalar) or ``wncs_<name>`` (an array);
        MicroPython: ``<NAME>``; the emulator's view: ``name``.
    ctype : str
        One of :data:`CTYPES`.
    unit : str
        The unit or Q format of the integer (``"ms"``, ``"rps, sig_frac fractional bits"``).
    doc : str
        One line: what the value is.
    group : Group
        The variants that carry it.
    lo, hi : int or str
        Inclusive range: an integer, an expression over other values, or None for the type's limit.
    length : str or None
        Arrays: the expression of the length; None for a scalar.
    const : bool or Group
        The runtime also takes it as a compile-time constant ``WNCS_K_<NAME>`` in
        ``wncs_consts.h`` (when its group is present; a :class:`Group` narrows that to the
        presence of that group).
    const_if_nonzero : bool
        The constant is emitted only when the value is not 0 (0 means "not available").
    choices : tuple or None
        The allowed values (enums), with the C macro of each in ``c_names``.
    source : str
        Where the value comes from (a design key or the board file), for error messages.
    c_name : str or None
        A C name other than the default.
    progmem : bool
        A C array kept in flash (``WNCS_PROGMEM``).
    """

    name: str
    ctype: str
    unit: str
    doc: str
    group: Group = Group.NODE
    lo: int | str | None = None
    hi: int | str | None = None
    length: str | None = None
    const: bool | Group = False
    const_if_nonzero: bool = False
    choices: tuple | None = None
    c_names: tuple | None = None
    source: str = ""
    c_name: str | None = None
    progmem: bool = False

    @property
    def is_array(self) -> bool:
        return self.length is not None

    @property
    def c_macro(self) -> str:
        """The C name: ``WNCS_TS_MS`` or ``wncs_profile_ms``."""
        if self.c_name:
            return self.c_name
        return f"wncs_{self.name}" if self.is_array else f"WNCS_{self.name.upper()}"

    @property
    def py_name(self) -> str:
        """The MicroPython name (``TS_MS``)."""
        return self.name.upper()

    @property
    def const_name(self) -> str:
        """The compile-time constant of ``wncs_consts.h`` (``WNCS_K_TS_MS``)."""
        return f"WNCS_K_{self.name.upper()}"


@dataclass(frozen=True)
class Text:
    """A string of the ABI: it reaches generated text (banners, comments, READMEs).

    ``kind`` is ``"label"`` (``charset`` a regular expression of the allowed characters,
    ``max_len`` the length limit) or ``"enum"`` (``choices``).
    """

    name: str
    kind: str
    doc: str
    source: str
    charset: str = ""
    max_len: int = 0
    choices: tuple = ()


def _p(*a, **k) -> Param:
    return Param(*a, **k)


_SMITH_C = tuple(m.c_name for m in FIRMWARE_DELAY_MODELS)
_AW_C = tuple(m.c_name for m in AntiWindup)
_SP_C = tuple(f"WNCS_SETPOINT_{m.name}" for m in SetpointSource)

#: The ABI, in the order the renderers write it.
PARAMS: tuple[Param, ...] = (
    # ------------------------------------------------------------------ node: every role
    _p("word_bits", "uint8_t", "bits", "word size of the fixed point (16: Uno and the MicroPython boards, 32: Due)",
       choices=(16, 32), const=True, source="board.word_bits", c_name="WNCS_DESIGN_WORD_BITS"),
    _p("ts_ms", "uint16_t", "ms", "sampling period Ts (thesis 2.5)", lo=1, hi=255, const=Group.SMITH, source="ts"),
    _p("sig_frac", "uint8_t", "fractional bits", "fractional bits of every signal (speeds in rps, duties in board counts)",
       lo=0, hi="word_bits - 2", const=True, source="the design's speed and duty ranges"),
    _p("rpc", "coef", "rps per count, rpc_frac fractional bits", "speed of one encoder count per sample (thesis 2.3.3)",
       lo=1, const=True, source="sensor.rps_per_count"),
    _p("rpc_frac", "uint8_t", "fractional bits", "fractional bits of rpc (at least sig_frac)", lo="sig_frac",
       hi="2 * word_bits - 2", const=True, source="sensor.rps_per_count"),
    _p("rpc_whole", "uint16_t", "signal LSBs per count", "rpc >> (rpc_frac - sig_frac) where that is exact "
       "for every count (16-bit words), else 0", lo=0, const=True, const_if_nonzero=True, source="sensor.rps_per_count"),
    _p("slots", "uint16_t", "slots per revolution", "encoder slots per revolution", lo=1, source="sensor.slots"),
    _p("pwm_full", "uint16_t", "board PWM counts", f"PWM full scale of the board (the design's unit: {MODEL_FULL_SCALE} counts)",
       lo=1, const=True, source="board.pwm.bits"),
    _p("duty_q12_a", "uint16_t", "-", "duty -> Q12 without a division: Q12_MAX = a pwm_full + b (0: divide)", lo=0,
       const=True, const_if_nonzero=True, source="board.pwm.bits"),
    _p("duty_q12_b", "uint16_t", "-", "(b duty + pwm_full/2) / pwm_full = ((b duty + pwm_full/2) m) >> 16 for every duty",
       lo=0, const=True, const_if_nonzero=True, source="board.pwm.bits"),
    _p("duty_q12_m", "uint16_t", "-", "the multiplier m of that quotient (0: the division is kept)", lo=0,
       const=True, const_if_nonzero=True, source="board.pwm.bits"),
    _p("link_baud", "uint32_t", "baud", "HC-05 link UART rate, 8N1", lo=1200, hi=2000000, source="link.baud"),
    _p("missed_frames_stop", "uint8_t", "samples", "the plant stops the motor after this many samples without control "
       "(link.failsafe_s in samples; counted in 8 bits)", lo=1, hi=254, source="link.failsafe_s"),
    _p("overdue_ms", "uint16_t", "ms", "the controller predicts a sensor frame this long after its expected arrival "
       "(link.overdue_s)", lo=1, hi="ts_ms - 1", source="link.overdue_s"),
    _p("rtt_max_ms", "uint16_t", "ms", "RTT estimate clamp (an outage saturates it): the delay table's last entry",
       lo=1, hi=TABLE_MAX_MS, source="wncs.registry.TABLE_MAX_MS"),
    _p("answer_max_age", "uint8_t", "samples", "the plant applies a control frame only if it answers one of its last "
       "this many samples (the RTT clamp in samples, rounded up)", lo=1, hi=255, source="ts"),
    _p("watchdog_ms", "uint16_t", "ms", "hardware watchdog of the nodes that drive the motor", lo=16, hi=8000,
       source="wncs.firmware.fixeddesign.WATCHDOG_MS"),
    _p("overrun_us", "uint32_t", "us", "a loop() longer than this is an overrun, counted in the log (sampling.overrun "
       "of Ts)", lo=1, hi="ts_ms * 1000", source="sampling.overrun"),
    _p("guard_duty_q12", "uint16_t", "Q12 of full PWM", "the motor interlock's duty: at or above it the motor must "
       "turn (wncs.design.guard)", lo=1, hi=4095, source="wncs.design.guard (the plant model)"),
    _p("guard_still_ms", "uint16_t", "ms", "that duty without an encoder edge this long latches FAULT stall",
       lo="2 * ts_ms", hi=60000, source="wncs.design.guard (the plant model and sensor.slots)"),
    _p("guard_over_counts", "uint16_t", "counts per sample", "more counts in a sample than this is an overspeed "
       "sample (far above the motor's top speed)", lo=1, hi=65534, source="wncs.design.guard (the plant model)"),
    _p("guard_over_samples", "uint8_t", "samples", "overspeed samples in a row that latch FAULT overspeed", lo=1,
       hi=255, source="wncs.design.guard"),
    _p("guard_edge_us", "uint16_t", "us", "the encoder glitch filter: an edge closer than this to the last one "
       "counted is rejected (0: closer than any board timer resolves)", lo=0, hi=65535,
       source="wncs.design.guard (the plant model and sensor.slots)"),
    _p("pot_full", "sig", "rps, sig_frac fractional bits", "setpoint of the full potentiometer (and the largest serial one)",
       lo=0, source="setpoint.pot_full_rps"),
    _p("setpoint_source", "uint8_t", "-", "where the setpoint comes from (--setpoint)", choices=tuple(range(len(SetpointSource))),
       c_names=_SP_C, source="--setpoint"),
    _p("profile_len", "uint8_t", "entries", "steps of the setpoint profile", lo=1, hi=255, source="setpoint.profile"),
    _p("profile_ms", "uint32_t", "ms", "from profile_ms[i] on, the setpoint is profile_sig[i] (increasing)",
       length="profile_len", source="setpoint.profile"),
    _p("profile_sig", "sig", "rps, sig_frac fractional bits", "the setpoint of each step", length="profile_len",
       lo=0, source="setpoint.profile"),
    _p("has_pi", "uint8_t", "flag", "1: the node runs the PI (a loop role)", choices=(0, 1), source="--role"),
    _p("has_smith", "uint8_t", "flag", "1: the controller runs a Smith predictor", choices=(0, 1), source="--controller"),
    _p("adaptive", "uint8_t", "flag", "1: the predictor's delay is the RTT estimate (adaptive Smith)", choices=(0, 1),
       source="--controller"),
    # ------------------------------------------------------------------ PI (thesis eq. 2.70), board counts
    _p("pi_kp", "coef", "board counts per rps, pi_kp_frac fractional bits", "proportional gain kp", Group.PI, lo=0,
       const=True, source="controller.kp"),
    _p("pi_ki_ts", "coef", "board counts per rps, pi_ki_frac fractional bits", "per-sample integral gain ki Ts", Group.PI,
       lo=0, const=True, source="controller.ki"),
    _p("pi_kb", "coef", "pi_kb_frac fractional bits", "back-calculation gain", Group.PI, lo=0, const=True,
       source="controller.backcalc_gain"),
    _p("pi_kp_frac", "uint8_t", "fractional bits", "fractional bits of kp", Group.PI, lo=0, hi="2 * word_bits - 2 - sig_frac",
       const=True, source="controller.kp"),
    _p("pi_ki_frac", "uint8_t", "fractional bits", "fractional bits of ki Ts", Group.PI, lo=0,
       hi="2 * word_bits - 2 - sig_frac", const=True, source="controller.ki"),
    _p("pi_kb_frac", "uint8_t", "fractional bits", "fractional bits of kb", Group.PI, lo=0,
       hi="2 * word_bits - 2 - sig_frac", const=True, source="controller.backcalc_gain"),
    _p("pi_sig_frac", "uint8_t", "fractional bits", "the signal format the PI reads (sig_frac)", Group.PI, lo="sig_frac",
       hi="sig_frac", const=True, source="the design's speed and duty ranges"),
    _p("pi_i_frac", "uint8_t", "fractional bits", "fractional bits of the integral and of u (the accumulator)", Group.PI,
       lo="sig_frac", hi="2 * word_bits - 2", const=True, source="controller.u_max"),
    _p("pi_mode", "uint8_t", "-", "anti-windup", Group.PI, choices=tuple(m.c_id for m in AntiWindup), c_names=_AW_C,
       const=True, source="controller.anti_windup"),
    _p("pi_u_min", "int16_t", "board PWM counts", "lower duty limit", Group.PI, lo=-32767, hi="pi_u_max", const=True,
       source="controller.u_min"),
    _p("pi_u_max", "int16_t", "board PWM counts", "upper duty limit", Group.PI, lo="pi_u_min", hi=32767, const=True,
       source="controller.u_max"),
    _p("pi_threshold", "int16_t", "board PWM counts", "the thesis anti-windup's integral threshold (section 2.7, step 8)",
       Group.PI, lo=-32767, hi=32767, const=True, source="controller.integral_threshold"),
    # ------------------------------------------------------------------ Smith predictor (thesis 4.7-4.8)
    _p("smith_kind", "uint8_t", "-", "delay realisation", Group.SMITH, choices=tuple(m.c_id for m in FIRMWARE_DELAY_MODELS),
       c_names=_SMITH_C, const=True, source="delay.model"),
    _p("plant_order", "uint8_t", "-", "order n of the predictor's plant model Ghat(z)", Group.SMITH, lo=1,
       hi=DF1_MAX_ORDER, const=True, source="plant_discrete"),
    _p("plant_frac", "uint8_t", "fractional bits", "fractional bits of Ghat's coefficients", Group.SMITH, lo=0,
       hi="word_bits - 1", const=True, source="plant_discrete"),
    _p("plant_b", "coef", "plant_frac fractional bits", "Ghat's numerator b_0 (= 0: strictly proper) .. b_n, input in board "
       "counts (thesis eq. 4.17)", Group.SMITH, length="plant_order + 1", source="plant_discrete.num"),
    _p("plant_a", "coef", "plant_frac fractional bits", "Ghat's denominator a_1 .. a_n (a_0 = 1)", Group.SMITH,
       length="plant_order", source="plant_discrete.den"),
    _p("tau_ms", "uint16_t", "ms", "the predictor's delay: fixed (classical) or initial (adaptive)", Group.SMITH, lo=0,
       hi=TABLE_MAX_MS, source="smith.tau_fixed / delay.tau"),
    _p("table_len", "uint16_t", "entries", "entries of the delay table (tau = 0, 1, 2 ... ms)", Group.TABLE,
       lo=TABLE_MAX_MS + 1, hi=TABLE_MAX_MS + 1, const=True, source="wncs.registry.TABLE_MAX_MS"),
    _p("table_step_ms", "uint8_t", "ms", "tau step of the table (the index is tau in ms itself)", Group.TABLE, lo=1, hi=1,
       source="wncs.registry.TABLE_MAX_MS"),
    _p("table_frac", "uint8_t", "fractional bits", "fractional bits of the table's coefficients", Group.TABLE, lo=0,
       hi="word_bits - 2", const=True, source="delay.model"),
    _p("delay_table", "coef", "table_frac fractional bits", "{c1, c2} of the Tustin all-pass (c2 + c1 z^-1 + z^-2) / "
       "(1 + c1 z^-1 + c2 z^-2) for each tau (thesis eq. 4.19/4.20)", Group.TABLE, length="2 * table_len",
       source="delay.model", progmem=True),
    _p("delay_3term", "uint8_t", "flag", "1: the all-pass runs as 3 products with plain sums, proven exact "
       "(fixedpoint.allpass_three_term_bound)", Group.TABLE, choices=(0, 1), const=True, const_if_nonzero=True,
       source="delay.model"),
    _p("smith_recip_m", "uint16_t", "-", "tau div Ts = (tau M) >> S for every tau the ring holds", Group.EXACT, lo=1,
       const=True, source="ts"),
    _p("smith_recip_s", "uint8_t", "-", "the shift S of that reciprocal", Group.EXACT, lo=0, hi=31, const=True, source="ts"),
    _p("smith_weights", "coef", "word_bits - 2 fractional bits", "interpolation weight round(rem 2^(W-2) / Ts) for each "
       "rem = tau mod Ts", Group.EXACT, length="ts_ms", lo=0, const=True, source="ts"),
)

#: The strings of the ABI (what reaches banners, comments and READMEs besides integers).
TEXTS: tuple[Text, ...] = (
    Text("project", "label", "the design's name, printed in every generated file's banner", "project",
         charset=r"[A-Za-z0-9_.\- ]", max_len=64),
    Text("plant_method", "enum", "the discretisation of the plant model", "plant_discrete.method",
         choices=Discretisation.values()),
)

_BY_NAME = {p.name: p for p in PARAMS}
_TEXT_BY_NAME = {t.name: t for t in TEXTS}
_EXPR_NAME = re.compile(r"\b[a-z][a-z0-9_]*\b")

for _p_ in PARAMS:  # a wrong edit of the table fails at import, not in a user's build
    if _p_.ctype not in CTYPES or _p_.name in ("wncs",) or not re.fullmatch(r"[a-z][a-z0-9_]*", _p_.name):
        raise AssertionError(f"abi: bad parameter {_p_.name!r}")
    if _p_.c_names is not None and (_p_.choices is None or len(_p_.c_names) != len(_p_.choices)):
        raise AssertionError(f"abi: {_p_.name}: c_names need one name per choice")
    for _e in (_p_.lo, _p_.hi, _p_.length):
        if isinstance(_e, str):
            for _n in _EXPR_NAME.findall(_e):
                if _n not in _BY_NAME:
                    raise AssertionError(f"abi: {_p_.name}: unknown name {_n!r} in {_e!r}")
del _p_


def param(name: str) -> Param:
    """The parameter ``name`` (a programming error if there is none)."""
    return _BY_NAME[name]


def text(name: str) -> Text:
    """The string field ``name``."""
    return _TEXT_BY_NAME[name]


def params(groups: Iterable[Group]) -> tuple[Param, ...]:
    """The parameters of these groups, in declaration order."""
    g = set(groups)
    return tuple(p for p in PARAMS if p.group in g)


def groups_of(values: Mapping[str, object]) -> tuple[Group, ...]:
    """The groups a set of values carries (NODE always; the others as their first value says)."""
    present = {p.group for p in PARAMS if p.name in values}
    return tuple(g for g in Group if g is Group.NODE or g in present)


def type_range(ctype: str, word_bits: int) -> tuple[int, int]:
    """The range of a C type of the ABI (``sig``/``coef`` at ``word_bits``)."""
    bits, signed = CTYPES[ctype]
    bits = bits or int(word_bits)
    return (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if signed else (0, (1 << bits) - 1)


_OPS = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b, ast.Mult: lambda a, b: a * b}


def _eval(node, values, expr):
    if isinstance(node, ast.Expression):
        return _eval(node.body, values, expr)
    if isinstance(node, ast.Constant) and type(node.value) is int:
        return node.value
    if isinstance(node, ast.Name):
        return int(values[node.id])
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        return -_eval(node.operand, values, expr)
    if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
        return _OPS[type(node.op)](_eval(node.left, values, expr), _eval(node.right, values, expr))
    raise AssertionError(f"abi: unsupported expression {expr!r}")


def evaluate(expr: int | str, values: Mapping[str, object]) -> int:
    """An ABI range or length expression over ``values`` (names, integers, ``+ - *`` and parentheses)."""
    if isinstance(expr, int):
        return expr
    return _eval(ast.parse(expr, mode="eval"), values, expr)


def bounds(p: Param, values: Mapping[str, object]) -> tuple[int, int]:
    """The inclusive range of ``p`` for this set of values (its own range within its type's)."""
    tlo, thi = type_range(p.ctype, int(values["word_bits"]))
    lo = tlo if p.lo is None else max(tlo, evaluate(p.lo, values))
    hi = thi if p.hi is None else min(thi, evaluate(p.hi, values))
    return lo, hi


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def describe(p: Param, origin: str | None = None) -> str:
    """One line for a generated file's comment: the doc, the unit where the doc does not say it, the origin."""
    unit = "" if p.unit in ("-", "flag", "entries", "fractional bits") or p.unit in p.doc else f" ({p.unit})"
    return f"{p.doc}{unit}" + (f": {origin}" if origin else "")


def validate(values: Mapping[str, object], where: str = "the design") -> None:
    """Check a set of ABI values: every value of its groups present, of its type, within its range.

    Parameters
    ----------
    values : mapping
        name -> int (scalars) or sequence of int (arrays).
    where : str
        What the values came from, for the message.

    Raises
    ------
    WncsError
        One line naming the value, the design key it comes from, the value and its range.
    """
    if "word_bits" not in values:
        raise WncsError(f"{where}: the design ABI's word_bits is missing")
    groups = set(groups_of(values))
    known = {p.name for p in PARAMS}
    extra = sorted(set(values) - known)
    if extra:
        raise WncsError(f"{where}: {', '.join(extra)} are not values of the design ABI v{ABI_VERSION}")
    for p in PARAMS:
        if p.group not in groups:
            continue
        if p.name not in values:
            raise WncsError(f"{where}: the design ABI's {p.name} ({p.doc}) is missing")
        v = values[p.name]
        items = list(v) if p.is_array and isinstance(v, (list, tuple)) else None
        if p.is_array:
            if items is None:
                raise WncsError(f"{where}: {p.name} must be a list of integers")
            n = evaluate(p.length, values)
            if len(items) != n:
                raise WncsError(f"{where}: {p.name} has {len(items)} entries, the design ABI wants {p.length} = {n}")
        else:
            items = [v]
        lo, hi = bounds(p, values)
        for i, x in enumerate(items):
            what = p.name if not p.is_array else f"{p.name}[{i}]"
            if not _is_int(x):
                raise WncsError(f"{where}: {what} = {x!r} is not an integer ({p.ctype}, {p.unit})")
            if p.choices is not None and x not in p.choices:
                raise WncsError(f"{where}: {what} = {x} (from {p.source}) must be one of "
                                f"{', '.join(map(str, p.choices))}")
            if not lo <= x <= hi:
                raise WncsError(f"{where}: {what} = {x} (from {p.source}: {p.doc}) is outside {lo}..{hi} ({p.unit}); "
                                f"change {p.source} and run `wncs design` again")
    ms = values["profile_ms"]
    if any(b <= a for a, b in zip(ms, ms[1:])):
        raise WncsError(f"{where}: setpoint.profile's times must increase (profile_ms {list(ms)[:8]}...)")


def check_text(name: str, value: str) -> str:
    """A string field checked against its type; returns it, or raises one line naming the field."""
    t = text(name)
    if not isinstance(value, str):
        raise WncsError(f"{t.source} must be a string ({t.doc})")
    if t.kind == "enum":
        if value not in t.choices:
            raise WncsError(f"{t.source} = {value[:40]!r} must be one of {', '.join(t.choices)}")
        return value
    if not value or len(value) > t.max_len:
        raise WncsError(f"{t.source} must be 1..{t.max_len} characters ({t.doc}), not {len(value)}")
    bad = sorted({c for c in value if not re.fullmatch(t.charset, c)})
    if bad:
        shown = ", ".join(repr(c) for c in bad[:5])
        raise WncsError(f"{t.source} = {value[:40]!r} has characters it may not hold ({shown}); use letters, digits, "
                        "space, '-', '_' and '.'")
    return value
