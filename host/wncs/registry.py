"""The one registry of wncs's variants: every name a user types and every size the C runtime shares.

Each variant is a member of a small :class:`~enum.StrEnum` whose ``.value`` is the string as users
type it (``--controller adaptive-smith``, ``model = "dfr"``); a member *is* that string, so it
compares, hashes and serialises (JSON, TOML, f-strings) as the plain name. Each member carries a
one-line ``description`` and its ``thesis`` reference. Nothing else in wncs spells a variant name
as a string literal (``tests/package/test_registry.py`` checks it with :mod:`ast`): argparse choices,
config and design validation, code generation, the scenarios, the reference controller and the
emulator all take their lists and their comparisons from here.

The numbers the C runtime and the Python models share (ring sizes, the Q12 duty scale, the model
full scale, the delay-table length) live here too, as do the C ids of the variants the firmware
realises; :mod:`wncs.firmware.variants` renders them into the generated header
``wncs_variants.h`` that the runtime includes, so the C has no second copy.

This module imports nothing from wncs but :mod:`wncs.errors`: every layer (design, firmware,
sim, tools, commands) may use it.
"""

from __future__ import annotations

from enum import StrEnum

from wncs.errors import WncsError

__all__ = [
    "Variant",
    "ControllerKind",
    "DelayModel",
    "AntiWindup",
    "SmithMode",
    "Role",
    "SetpointSource",
    "MotorFault",
    "NetworkPreset",
    "OpenLoop",
    "GainsChoice",
    "OrderRule",
    "LinkAuth",
    "Discretisation",
    "BoardKind",
    "EncoderPull",
    "LinkDirection",
    "FIRMWARE_CONTROLLERS",
    "EMULATED_CONTROLLERS",
    "PREDICTOR_CONTROLLERS",
    "FIRMWARE_DELAY_MODELS",
    "SERIES_DELAY_MODELS",
    "LOOP_ROLES",
    "RTT_RING",
    "SMITH_RING",
    "LOST_FRAMES_MAX",
    "DUTY_Q12_MAX",
    "MODEL_FULL_SCALE",
    "TABLE_MAX_MS",
    "HOLD_SATURATED_MS",
    "names",
    "shared_constants",
]


class Variant(StrEnum):
    """Base of the registry's enums: ``Member = value, description, thesis[, extra...]``.

    ``thesis`` is the section, equation or figure of the thesis the variant comes from, ``""`` for the
    variants wncs adds (the clamp and back-calculation anti-windup, the serial setpoint). ``extra``
    holds the per-enum attributes (exposed by properties of each subclass).
    """

    def __new__(cls, value: str, description: str = "", thesis: str = "", *extra):
        obj = str.__new__(cls, value)
        obj._value_ = value
        obj.description = description
        obj.thesis = thesis
        obj._extra = extra
        return obj

    @classmethod
    def values(cls) -> tuple[str, ...]:
        """The names as users type them, in declaration order."""
        return tuple(m.value for m in cls)

    @classmethod
    def parse(cls, value, what: str, choices=None) -> "Variant":
        """``value`` as a member, or a one-line :class:`~wncs.errors.WncsError` naming ``what`` and the choices.

        Parameters
        ----------
        value
            The user's string (or a member).
        what : str
            How the error names the setting (``"--controller"``, ``"delay.model"``).
        choices : iterable of members, optional
            The allowed subset (default: every member).
        """
        allowed = tuple(cls) if choices is None else tuple(choices)
        for m in allowed:
            if value == m.value:
                return m
        raise WncsError(f"unknown {what} {value!r}; choose one of {', '.join(m.value for m in allowed)}")


# --------------------------------------------------------------------------- controllers
class ControllerKind(Variant):
    """What closes the loop on the controller node (``--controller``)."""

    PI = "pi", "discrete PI alone", "2.6.2, eq. 2.58/2.70", False, False
    SMITH = "smith", "classical digital Smith predictor with a fixed delay + PI", "4.7.2-4.8, fig. 4.17", True, False
    ADAPTIVE_SMITH = ("adaptive-smith", "adaptive Smith predictor, delay from the online RTT estimator + PI",
                      "4.8.2, fig. 4.24", True, True)
    WIRED = "wired", "PI on one board, no network (emulator and scenarios only)", "fig. 2.17", False, False

    @property
    def predictor(self) -> bool:
        """Runs a Smith predictor (``smith``, ``adaptive-smith``)."""
        return self._extra[0]

    @property
    def adaptive(self) -> bool:
        """The predictor's delay follows the RTT estimate (``adaptive-smith``)."""
        return self._extra[1]

    @property
    def fixed_delay(self) -> bool:
        """The predictor uses a fixed delay (``--delay``, ``smith.tau_fixed``)."""
        return self.predictor and not self.adaptive


#: ``gen-firmware --controller`` (the wired loop is ``--role wired`` with the PI).
FIRMWARE_CONTROLLERS = (ControllerKind.PI, ControllerKind.SMITH, ControllerKind.ADAPTIVE_SMITH)
#: What the emulator, the scenarios and ``wncs simulate --controller`` run.
EMULATED_CONTROLLERS = tuple(ControllerKind)
#: The controllers with a Smith predictor.
PREDICTOR_CONTROLLERS = tuple(k for k in ControllerKind if k.predictor)


# --------------------------------------------------------------------------- delay models
class DelayModel(Variant):
    """Approximations of the delay ``e^{-tau s}`` (``delay.model``, ``--delay-model``).

    ``c_id`` is the C ``WNCS_SMITH_<NAME>`` value of the models the firmware realises (exact, pade,
    dfr), ``None`` for the others; ``tustin_eq`` the thesis equation of the realised Tustin all-pass.
    """

    EXACT = "exact", "the exact delay: ring buffer of past samples, linear interpolation", "4.5", 0, None
    PADE = "pade", "[n/n] Pade approximant of exp(-x)", "Table 4.2", 1, "4.20, corrected"
    DFR = "dfr", "direct-frequency-response fit (published constants)", "Table 4.2", 2, "4.19"
    MARSHALL = "marshall", "Marshall's series (published constants)", "Table 4.2", None, None
    PRODUCT = "product", "e^{-x/2} / e^{x/2}, each half its 2nd-order Taylor polynomial", "Table 4.2", None, None
    LAGUERRE = "laguerre", "two cascaded first-order Pade sections of tau/2", "Table 4.2", None, None
    PAYNTER = "paynter", "Paynter's series (published constants)", "Table 4.2", None, None

    @property
    def c_id(self) -> int | None:
        """The firmware's ``WNCS_SMITH_*`` id, ``None`` if the firmware does not realise the model."""
        return self._extra[0]

    @property
    def firmware(self) -> bool:
        """The C runtime realises this model (``wncs_smith``)."""
        return self.c_id is not None

    @property
    def series(self) -> bool:
        """A rational series of Table 4.2 (everything but ``exact``)."""
        return self is not DelayModel.EXACT

    @property
    def tustin_eq(self) -> str | None:
        """Thesis equation of the discrete (Tustin) all-pass the firmware tabulates."""
        return self._extra[1]

    @property
    def c_name(self) -> str:
        """The C macro of a firmware model (``WNCS_SMITH_DFR``)."""
        if not self.firmware:
            raise WncsError(f"the delay model {self.value!r} has no firmware realisation")
        return f"WNCS_SMITH_{self.name}"


#: The delay models the firmware realises (``wncs_smith``), in C id order.
FIRMWARE_DELAY_MODELS = tuple(sorted((m for m in DelayModel if m.firmware), key=lambda m: m.c_id))
#: The six rational series in the row order of Table 4.2 (``wncs delay-model``, Table 4.3).
SERIES_DELAY_MODELS = (DelayModel.PADE, DelayModel.MARSHALL, DelayModel.PRODUCT, DelayModel.LAGUERRE,
                       DelayModel.PAYNTER, DelayModel.DFR)


# --------------------------------------------------------------------------- PI
class AntiWindup(Variant):
    """Anti-windup of the PI position algorithm (``controller.anti_windup``, docs/formats.md).

    The declaration order is the C ``WNCS_AW_*`` id (``c_id``).
    """

    NONE = "none", "integrate always; only the output is clamped", "2.7"
    THESIS = "thesis", "the thesis's rule: on saturation the integral is set to a threshold", "2.7, Listing 2.1"
    CLAMP = "clamp", "conditional integration: no integration while saturated in the error's direction", ""
    BACKCALC = "backcalc", "back-calculation: the integral tracks the clamped output (gain backcalc_gain)", ""

    @property
    def c_id(self) -> int:
        """The C ``WNCS_AW_*`` value."""
        return list(AntiWindup).index(self)

    @property
    def c_name(self) -> str:
        """The C macro (``WNCS_AW_BACKCALC``)."""
        return f"WNCS_AW_{self.name}"


# --------------------------------------------------------------------------- the predictor's plant model
class PredictorModel(Variant):
    """The plant model the Smith predictor runs (``smith.model``, ``design.json`` ``plant_discrete``)."""

    ENCODER = ("encoder", "the plant as the encoder node measures it: its mean speed over each period "
                          "(wncs.design.trueloop)", "")
    SAMPLED = "sampled", "the ZOH model with the speed sampled at the tick (the thesis's)", "2.6.1, eq. 2.41"


# --------------------------------------------------------------------------- Smith modes
class SmithMode(Variant):
    """The design's Smith predictor (``smith.mode``) and the controller it defaults to."""

    NONE = "none", "no predictor: the PI alone", "2.6.2", ControllerKind.PI
    CLASSICAL = "classical", "fixed delay smith.tau_fixed", "4.8, fig. 4.17", ControllerKind.SMITH
    ADAPTIVE = "adaptive", "delay from the online RTT estimator", "4.8.2, fig. 4.24", ControllerKind.ADAPTIVE_SMITH

    @property
    def controller(self) -> ControllerKind:
        """The controller ``gen-firmware`` and ``wncs simulate`` run for this mode by default."""
        return self._extra[0]


# --------------------------------------------------------------------------- node roles
class Role(Variant):
    """The node roles of ``gen-firmware --role`` (one sketch template each).

    ``description`` is the sentence of the project README.
    """

    PLANT = ("plant", "Clock-driven plant node (thesis 3.10, fig. 3.14): every Ts it sends the encoder count, the echo "
             "of the last control frame applied and its status; it applies each control duty on arrival and stops the "
             "motor when control frames stop coming.", "3.10, fig. 3.14", "motor", "link")
    CONTROLLER = ("controller", "Event-driven controller node (thesis 3.10, 4.3, 4.8): on each sensor frame it runs "
                  "the RTT estimator, the Smith predictor (if any) and the PI, and answers with a control frame.",
                  "3.10, 4.3, 4.8", "loop", "link")
    WIRED = ("wired", "Single-board loop (thesis fig. 2.17): encoder, PI and PWM on one board, no network.",
             "fig. 2.17", "loop", "motor")
    ECHO_MASTER = ("echo-master", "Network test, node 1 (thesis 3.10.1, fig. 3.17): sends 1..150 clock-driven every "
                   "Ts and logs what comes back with its round-trip time.", "3.10.1, fig. 3.17", "link")
    ECHO_SLAVE = ("echo-slave", "Network test, node 2 (thesis fig. 3.17): echoes every byte it receives, "
                  "event-driven.", "fig. 3.17", "link")
    IDENT = ("ident", "Identification-data node (thesis 2.4.5): plays a random 'potentiometer' duty sequence and "
             "logs duty and encoder counts every Ts, for `wncs capture` and `wncs identify`.", "2.4.5", "motor")
    HC05_AT = ("hc05-at", "HC-05 AT-command passthrough (thesis 3.9.2, table 3.3) at 38400 baud for `wncs hc05`.",
               "3.9.2, table 3.3")

    @property
    def loop(self) -> bool:
        """Runs a control loop (``--controller`` and ``--setpoint`` apply)."""
        return "loop" in self._extra

    @property
    def motor(self) -> bool:
        """Drives the motor and reads the encoder."""
        return "motor" in self._extra

    @property
    def link(self) -> bool:
        """Talks over the HC-05 link."""
        return "link" in self._extra

    @property
    def macro(self) -> str:
        """``WNCS_ROLE_<macro>`` of the generated code (``ECHO_MASTER``)."""
        return self.name

    @property
    def template(self) -> str:
        """The sketch template's stem under ``templates/roles/`` (``echo_master``)."""
        return self.name.lower()


#: Roles that run a control loop.
LOOP_ROLES = tuple(r for r in Role if r.loop)


class SetpointSource(Variant):
    """Where a loop node's setpoint comes from (``--setpoint``)."""

    PROFILE = "profile", "the design's programmed setpoint profile, repeated", "3.10"
    POT = "pot", "a potentiometer on the analogue pin (0..setpoint.pot_full_rps of the design)", "3.10"
    SERIAL = "serial", "'S<rps>' lines on the log port", ""


class MotorFault(Variant):
    """The motor faults the interlock of a motor node latches (``wncs_guard``; the sensor frame's ``fault``).

    The code is the member's index (0: none). A latched fault holds the PWM at 0 until the node is reset.
    """

    NONE = "none", "no fault", ""
    STALL = "stall", "duty above the guard's threshold and no encoder edge for guard_still_ms: a cut encoder wire, " \
        "an encoder stuck high or low, a blocked rotor", ""
    OVERSPEED = "overspeed", "encoder counts far above the motor's top speed for guard_over_samples samples in a " \
        "row: electrical noise on the encoder line", ""
    INIT = "init", "a board init step failed (timer, PWM, encoder interrupt): the node never drives the motor", ""

    @property
    def code(self) -> int:
        """The code on the link and in the logs."""
        return list(MotorFault).index(self)

    @classmethod
    def name_of(cls, code: int) -> str:
        """The fault's name for a code; ``code <n>`` for a code this version does not know."""
        members = list(cls)
        return members[code].value if 0 <= int(code) < len(members) else f"code {int(code)}"


class NetworkPreset(Variant):
    """The built-in network models of ``--network`` (``fixed:S`` and trace files are parsed by wncs.sim.network)."""

    WIRED = "wired", "no link: the single-board loop", "fig. 2.17"
    P2P = "p2p", "point-to-point Bluetooth link (about 60-80 ms round trip)", "4.8, fig. 4.18-4.19"
    RELAY = "relay", "two intermediate relay nodes (160-400 ms round trip, varying)", "4.8.1, fig. 4.20-4.23"


class OpenLoop(Variant):
    """The open loops ``wncs margins --loop`` analyses against delay (thesis chapter 5)."""

    PLANT = "plant", "the plant G(s) alone", "eq. 5.14, Table 5.1"
    PI = "pi", "the continuous PI loop (kp + ki/s) G(s)", "5"
    PI_DISCRETE = "pi-discrete", "C(z) G_zoh(z), C = kp + ki Ts/(1 - z^-1), the speed sampled at the tick", "eq. 2.58, 5"
    PI_ENCODER = ("pi-encoder", "the loop the node closes: C(z) with the encoder's mean speed over each period "
                  "of the ZOH plant (wncs.design.trueloop)", "")

    @property
    def sampled(self) -> bool:
        """A discrete loop with the plant's dead time inside its ZOH model."""
        return self in (OpenLoop.PI_DISCRETE, OpenLoop.PI_ENCODER)


class BoardKind(Variant):
    """What a board file targets (``board.kind``): generated C (PlatformIO) or MicroPython."""

    C = "c", "fixed-point C99 runtime + Arduino sketch, built by PlatformIO", "2.2.1"
    MICROPYTHON = "micropython", "the same integer node logic as MicroPython modules (rp2, esp32 ports)", ""


class EncoderPull(Variant):
    """The pull resistor of a MicroPython board's encoder input (``encoder.pull``, machine.Pin)."""

    NONE = "none", "no pull resistor (the HC-020K drives the line)", ""
    UP = "up", "machine.Pin.PULL_UP", ""
    DOWN = "down", "machine.Pin.PULL_DOWN", ""


class LinkDirection(Variant):
    """Which way a scheduled link fault acts (``+blackout=START:LEN[:hold|drop][:up|down|both]``)."""

    UP = "up", "plant -> controller (sensor frames)", ""
    DOWN = "down", "controller -> plant (control frames)", ""
    BOTH = "both", "both directions", ""


class OrderRule(Variant):
    """How ``wncs identify`` picks the model order (``--order-rule``)."""

    BIC = "bic", "the lowest Bayesian information criterion on the estimation data", ""
    THESIS = "thesis", "fits within 2 percentage points: the lower order", "2.4.10"


class GainsChoice(Variant):
    """Where ``wncs design --gains`` takes the PI gains from."""

    TUNER = "tuner", "the crossover/phase-margin tuner", "2.6.3.1"
    ROOT_LOCUS = "root-locus", "the root-locus design", "2.6.3.2"
    THESIS = "thesis", "the thesis's published tuner gains", "2.7"


class LinkAuth(Variant):
    """The link's authentication (``[link] auth``, ``link.auth``; docs/security.md)."""

    NONE = "none", "no tag: the thesis's link (protocol v2)", "3.10"
    CHASKEY12_32 = "chaskey12-32", "every frame tagged: Chaskey-12 under the pair's key, 32 bits (protocol v3)", ""


class Discretisation(Variant):
    """How the plant model is discretised (``[design] discretization``, ``plant_discrete.method``).

    ``control_method`` is the name :func:`control.sample_system` takes.
    """

    ZOH = "zoh", "zero-order hold: the PWM holds each duty for a sample (the model that runs)", "2.6.1, eq. 2.41", "zoh"
    TUSTIN = "tustin", "bilinear transform", "4.5, eq. 4.6", "tustin"
    EULER = "euler", "forward difference, s = (z - 1)/Ts", "", "euler"
    BACKWARD = "backward", "backward difference, s = (z - 1)/(z Ts)", "2.6.3.1", "backward_diff"
    MATCHED = "matched", "matched pole-zero", "", "matched"

    @property
    def control_method(self) -> str:
        """The method name of python-control's ``sample_system``."""
        return self._extra[0]


# --------------------------------------------------------------------------- shared sizes
#: Outstanding message ids the RTT estimator remembers (C ``WNCS_RTT_RING``; docs/formats.md
#: "ring of the last 32 ids"). A power of two (the slot is ``id mod RTT_RING``), at most 32 (the
#: C keeps one ``uint32_t`` bit per slot).
RTT_RING = 32
#: Past ``yhat`` kept by the exact delay (C ``WNCS_SMITH_RING``): tau <= (SMITH_RING - 1) Ts - 1 ms.
#: A power of two in 4..256 (8-bit ring index).
SMITH_RING = 32
#: Lost uplink frames the predictor catches up on at most (``SMITH_RING - 1``: older history is gone).
LOST_FRAMES_MAX = SMITH_RING - 1
#: Full scale of the duty on the link: a Q12 fraction of full PWM (C ``WNCS_DUTY_Q12_MAX``).
DUTY_Q12_MAX = (1 << 12) - 1
#: Full scale of the design's input unit: 8-bit PWM counts (thesis 2.7; C ``WNCS_MODEL_FULL_SCALE``).
MODEL_FULL_SCALE = (1 << 8) - 1
#: Largest delay of the adaptive predictor's table (1 ms steps) and the RTT clamp (C ``WNCS_TABLE_MAX_MS``):
#: a 9-bit delay index.
TABLE_MAX_MS = (1 << 9) - 1
#: ``hold_ms`` of a sensor frame saturates here (8 bits) and then is no measurement.
HOLD_SATURATED_MS = (1 << 8) - 1

for _n, _lo, _hi, _v in (("RTT_RING", 2, 32, RTT_RING), ("SMITH_RING", 4, 256, SMITH_RING)):
    if _v & (_v - 1) or not _lo <= _v <= _hi:  # pragma: no cover - a wrong edit of this file
        raise AssertionError(f"{_n} = {_v} must be a power of two in {_lo}..{_hi}")


def names(variants) -> tuple[str, ...]:
    """Plain strings of some variants (for argparse ``choices``, whose error message shows their repr)."""
    return tuple(v.value for v in variants)


def shared_constants() -> list[tuple[str, int, str]]:
    """The numbers the runtimes share with the Python side: ``(NAME, value, comment)``.

    One table for every target: :mod:`wncs.firmware.variants` renders it into the C header
    ``wncs_variants.h`` (``#define WNCS_<NAME> <value>u``) and the MicroPython module
    ``wncs_variants.py`` (``<NAME> = <value>``).
    """
    rows = [
        ("RTT_RING", RTT_RING, "outstanding ids of the RTT estimator (power of two, <= 32)"),
        ("SMITH_RING", SMITH_RING, "past yhat of the exact delay (power of two, 4..256)"),
        ("LOST_FRAMES_MAX", LOST_FRAMES_MAX, "lost uplink frames the predictor catches up on"),
        ("DUTY_Q12_MAX", DUTY_Q12_MAX, "link duty full scale (Q12 fraction of full PWM)"),
        ("MODEL_FULL_SCALE", MODEL_FULL_SCALE, "design input full scale (8-bit PWM counts)"),
        ("TABLE_MAX_MS", TABLE_MAX_MS, "largest delay of the predictor's table and RTT clamp (ms)"),
        ("HOLD_SATURATED_MS", HOLD_SATURATED_MS, "a saturated hold_ms: no RTT measurement"),
    ]
    rows += [(f"SMITH_{m.name}", m.c_id, f"delay model '{m.value}' (thesis {m.thesis})") for m in FIRMWARE_DELAY_MODELS]
    rows += [(f"AW_{m.name}", m.c_id, f"anti-windup '{m.value}'") for m in AntiWindup]
    rows += [(f"SETPOINT_{m.name}", i, f"setpoint source '{m.value}'") for i, m in enumerate(SetpointSource)]
    rows += [(f"FAULT_{m.name}", m.code, f"motor fault '{m.value}'") for m in MotorFault]
    return rows
