"""The float reference of the controller node: Smith predictor and event logic.

:class:`SmithPredictor` is docs/formats.md "The Smith predictor" (thesis fig.
4.11/4.17, eq. 4.13) in floating point::

    yhat[k]   = Ghat(z) applied to the duty actually sent (after saturation and rounding)
    yhat_d[k] = G_d(z) applied to yhat
    y_fb[k]   = y_meas[k] + yhat[k] - yhat_d[k]       # the (1 - G_d) Ghat block
    u[k]      = PI(r[k] - y_fb[k])

with the delay models of :func:`wncs.design.delay.discrete`: ``exact`` is the ring
buffer with linear interpolation between neighbouring samples (the FIR
``discrete('exact', tau, ts)``), ``pade`` / ``dfr`` the second-order Tustin
all-pass, whose state is kept when ``tau`` changes (only the coefficients
switch), as in ``firmware/wncs_smith.c``.

:class:`ReferenceController` mirrors the controller and wired node steps of
``firmware/wncs_node.c`` (``wncs_ctrl_on_sensor``, ``wncs_ctrl_on_loop``,
``wncs_wired_on_tick``) in float, sample for sample, with the same rules in
the same order and the same state names, so that the fixed-point C node run by
:mod:`wncs.sim.emulator` (and directly by ``tests/firmware/test_node_c.py``) can be
checked against it: the restart rules (link back after an outage, the plant
has just stopped the motor), the RTT estimator (:class:`wncs.design.rtt.RttEstimator`,
run in ms as the C does), the overdue-frame prediction (``wncs_ctrl_on_time``:
the model steps over a sample whose frame is overdue and the duty in use answers
it; late frames of predicted samples and released bursts do not step the PI; the
model held at rest while the plant reports STOPPED),
the setpoint (:class:`Setpoint`: ``wncs_setpoint_*``, the repeated profile,
the potentiometer, the serial ``S<rps>`` command), and the PI position
algorithm (:class:`wncs.design.pi.PIController`), all in the board's PWM
counts (gains and limits x ``pwm_max / MODEL_FULL_SCALE``, model input gain / that
scale, as :func:`wncs.firmware.fixeddesign.fixed_design` does). The variant (controller, delay model,
fixed delay) is resolved by :func:`wncs.design.loop.resolve_loop`, as ``gen-firmware`` does.

With a perfect model (``Ghat = G``, ``G_d`` = the loop delay) the predictor
removes the delay from the characteristic equation (thesis eq. 4.16): the
closed loop is the delay-free loop followed by the delay
(``tests/sim/test_smith.py``).
"""

from __future__ import annotations

import math

from wncs.design import delay as delay_mod
from wncs.design.discretize import as_discrete
from wncs.design.loop import resolve_loop
from wncs.design.pipeline import pot_full_rps
from wncs.design.pi import PIController, PIGains
from wncs.design.rtt import RttEstimator
from wncs.errors import WncsError
from wncs.firmware.boards import load_board
from wncs.firmware.protocol import PROTOCOL
from wncs.registry import (
    EMULATED_CONTROLLERS,
    FIRMWARE_DELAY_MODELS,
    HOLD_SATURATED_MS,
    LOST_FRAMES_MAX,
    MODEL_FULL_SCALE,
    SMITH_RING,
    TABLE_MAX_MS,
    ControllerKind,
    DelayModel,
    Role,
    SetpointSource,
)

#: the sensor frame's status bits the controller reads
_STOPPED = PROTOCOL.bit("sensor", "status", "stopped")
_BOOT = PROTOCOL.bit("sensor", "status", "boot")

__all__ = [
    "SmithPredictor",
    "Setpoint",
    "ReferenceController",
]


class SmithPredictor:
    """Float Smith predictor (thesis eq. 4.13, fig. 4.17; docs/formats.md).

    Parameters
    ----------
    plant_dz : DiscreteTF, discrete python-control system or (num, den)
        The model ``Ghat(z)`` (coefficients of ``z^0, z^-1, ...``); must be
        strictly proper (``b0 = 0``, as every ZOH model), so that ``y_fb[k]``
        exists before ``u[k]`` is computed.
    kind : DelayModel or str
        Delay model ``G_d``, one of :data:`wncs.registry.FIRMWARE_DELAY_MODELS`.
    tau : float
        Initial delay (s), >= 0.
    ts : float, optional
        Sampling period (s); needed for a ``(num, den)`` pair.
    tau_max : float, optional
        Largest delay used (s); larger values are clamped. For ``exact`` the
        ring of :data:`wncs.registry.SMITH_RING` samples bounds it anyway at
        ``(SMITH_RING - 1) ts - 1 ms`` (the C's clamp, in its 1 ms resolution).

    Notes
    -----
    Per sample: ``y_fb = p.feedback(y_meas)``, ``u = PI(r - y_fb)``, send
    ``u``, ``p.sent(u)``. :meth:`feedback` steps ``Ghat`` with the duty of the
    last :meth:`sent`; calling it again without :meth:`sent` (a lost uplink
    frame: the plant held the duty) steps the model on with the same duty,
    exactly as ``wncs_smith_feedback`` does.
    """

    def __init__(self, plant_dz, kind: str = DelayModel.EXACT, tau: float = 0.0, ts: float | None = None,
                 tau_max: float | None = None):
        g = as_discrete(plant_dz, ts)
        kind = DelayModel.parse(kind, "Smith predictor delay model", FIRMWARE_DELAY_MODELS)
        b, a = list(g.num), list(g.den)
        if abs(b[0]) > 1e-12 * max(1.0, max(abs(x) for x in b)):
            raise WncsError("the Smith predictor's plant model must be strictly proper (b0 = 0), as a ZOH model is")
        self.ts = float(g.ts)
        self.kind = kind
        self._b = [float(x) for x in b[1:]]          # b1..bn
        self._a = [float(x) for x in a[1:]]          # a1..an
        self.order = len(self._a)
        ring_max = (SMITH_RING - 1) * self.ts - 1e-3
        if kind is DelayModel.EXACT:
            tau_max = ring_max if tau_max is None else min(float(tau_max), ring_max)
        self.tau_max = math.inf if tau_max is None else float(tau_max)
        self.tau = math.nan
        self._dnum = [1.0]
        self._dden = [1.0]
        self.reset()
        self.set_tau(tau)

    def reset(self) -> None:
        """Zero the model and delay histories and the last duty (the delay setting is kept)."""
        n = self.order
        self._u = [0.0] * n          # u[k-1] .. u[k-n] fed to Ghat
        self._y = [0.0] * n          # yhat[k-1] .. yhat[k-n]
        self._ring = [0.0] * SMITH_RING  # yhat[k], yhat[k-1], ... (exact)
        self._dx = [0.0, 0.0]        # pade/dfr: yhat[k-1], yhat[k-2]
        self._dy = [0.0, 0.0]        # pade/dfr: yhat_d[k-1], yhat_d[k-2]
        self.u_prev = 0.0
        self.yhat = 0.0
        self.yhat_d = 0.0

    def set_tau(self, tau: float) -> None:
        """Use delay ``tau`` (s) from the next sample on (coefficients only; state kept)."""
        try:
            tau = float(tau)
        except (TypeError, ValueError):
            raise WncsError(f"Smith predictor delay must be a number of seconds (got {tau!r})") from None
        if not math.isfinite(tau) or tau < 0:
            raise WncsError(f"Smith predictor delay must be a finite number >= 0 s (got {tau!r})")
        tau = min(tau, self.tau_max)
        if tau == self.tau:
            return
        self.tau = tau
        num, den = delay_mod.discrete(self.kind, tau, self.ts)
        self._dnum = [float(x) for x in num]
        self._dden = [float(x) for x in den]

    def feedback(self, y_meas: float) -> float:
        """``y_fb[k] = y_meas[k] + yhat[k] - yhat_d[k]``: advance ``Ghat`` with the last duty sent."""
        u, y = self._u, self._y
        if self.order:
            u.insert(0, self.u_prev)
            u.pop()
        yh = sum(bi * ui for bi, ui in zip(self._b, u)) - sum(ai * yi for ai, yi in zip(self._a, y))
        if self.order:
            y.insert(0, yh)
            y.pop()
        if self.kind is DelayModel.EXACT:
            ring = self._ring
            ring.insert(0, yh)
            ring.pop()
            yd = sum(c * v for c, v in zip(self._dnum, ring))
        else:
            nb, na = self._dnum, self._dden
            dx, dy = self._dx, self._dy
            yd = nb[0] * yh
            for j in range(1, len(nb)):
                yd += nb[j] * dx[j - 1] - na[j] * dy[j - 1]
            dx.insert(0, yh)
            dx.pop()
            dy.insert(0, yd)
            dy.pop()
        self.yhat, self.yhat_d = yh, yd
        return float(y_meas) + yh - yd

    def sent(self, duty: float) -> None:
        """Record the duty actually sent at sample k; it drives ``Ghat`` at sample k+1."""
        self.u_prev = float(duty)


def _board_pwm_max(board) -> int:
    if isinstance(board, (int,)) and not isinstance(board, bool):
        if board < 1:
            raise WncsError(f"board PWM full scale must be >= 1 (got {board!r})")
        return int(board)
    return load_board(str(board)).pwm_max


class Setpoint:
    """The setpoint of the controller and wired nodes (``wncs_setpoint_t`` of firmware/wncs_node.c), rps.

    Parameters
    ----------
    profile_ms : sequence of int
        Step times (ms, increasing): from ``profile_ms[i]`` on the setpoint is ``profile_r[i]``.
    profile_r : sequence of float
        Step values, rps.
    t0_ms : int
        ``millis()`` at the start.
    source : SetpointSource or str
    full : float
        Setpoint of the full potentiometer and the largest serial setpoint, rps.

    Notes
    -----
    The profile repeats with period ``last + (last - previous) + 1`` ms: ``t = (now - t0) % period``.
    As the C, the offset of the current repetition (:attr:`base_ms`) is kept, so that the every-frame
    case needs no division; the value is the same. Unlike the C, times do not wrap at 2^32 ms.
    """

    def __init__(self, profile_ms, profile_r, t0_ms: int = 0, source: str = SetpointSource.PROFILE, full: float = 200.0):
        source = SetpointSource.parse(source, "setpoint source")
        self.profile_ms = [int(t) for t in profile_ms]
        self.profile_r = [float(r) for r in profile_r]
        if not self.profile_ms or len(self.profile_ms) != len(self.profile_r):
            raise WncsError("the setpoint profile needs at least one (time, value) step")
        self.source = source
        self.full = float(full)
        last = self.profile_ms[-1]
        prev = self.profile_ms[-2] if len(self.profile_ms) > 1 else 0
        self.period_ms = last + (last - prev) + 1
        self.t0_ms = int(t0_ms)
        self.base_ms = 0
        self.i = 0
        self.pot_sp = 0.0
        self.serial_acc = -1
        self.serial_sp = 0.0

    def pot(self, q10: int) -> None:
        """A potentiometer reading, 0..1023 (``wncs_setpoint_pot``)."""
        self.pot_sp = int(q10) * self.full / 1023.0

    def serial(self, ch: int) -> None:
        """One character of ``S<whole rps>\\n`` (``wncs_setpoint_serial``); anything else abandons the command."""
        if ch == ord("S"):
            self.serial_acc = 0
        elif ord("0") <= ch <= ord("9") and 0 <= self.serial_acc < 100000:
            self.serial_acc = self.serial_acc * 10 + (ch - ord("0"))
        elif ch in (ord("\n"), ord("\r")) and self.serial_acc >= 0:
            self.serial_sp = min(float(self.serial_acc), self.full)
            self.serial_acc = -1
        else:
            self.serial_acc = -1

    def at(self, now_ms: int) -> float:
        """The setpoint at ``millis() = now_ms`` (``wncs_setpoint_at``), rps."""
        if self.source is SetpointSource.POT:
            return self.pot_sp
        if self.source is SetpointSource.SERIAL:
            return self.serial_sp
        d = int(now_ms) - self.t0_ms
        t = d - self.base_ms
        if d < self.base_ms or t >= self.period_ms:
            if d >= self.base_ms and t - self.period_ms < self.period_ms:
                t -= self.period_ms  # the next repetition has begun
            else:
                t = d % self.period_ms  # the C reduces without a division (wncs_urem32): the same value
            self.base_ms = d - t
        ms = self.profile_ms
        if t < ms[self.i]:
            self.i = 0
        while self.i + 1 < len(ms) and t >= ms[self.i + 1]:
            self.i += 1
        return self.profile_r[self.i] if t >= ms[self.i] else 0.0

    __call__ = at


class ReferenceController:
    """The controller node of ``firmware/wncs_node.c`` (``wncs_ctrl_*``, ``wncs_wired_*``) in float.

    Parameters
    ----------
    design : dict
        ``design.json`` content.
    controller : ControllerKind or str
        One of :data:`wncs.registry.EMULATED_CONTROLLERS`; ``wired`` mirrors
        ``wncs_wired_on_tick`` (PI on each tick, no link).
    delay_model : DelayModel or str, optional
        Predictor delay model; default the design's (as ``gen-firmware``).
    delay : float, optional
        Fixed delay of the classical predictor (s); default ``smith.tau_fixed``.
    board : str or int
        Board name (its PWM full scale scales gains, limits and the model
        input, as :func:`wncs.firmware.fixeddesign.fixed_design`), or the full scale itself.

    Notes
    -----
    The state has the C's names (``link_up``, ``plant_stopped``, ``have_sample``,
    ``last_sample``, ``last_rx_ms``, ``seq``, ``setpoint``) and :meth:`on_sensor`,
    :meth:`on_loop`, :meth:`restart` and :meth:`on_tick` follow ``wncs_ctrl_on_sensor``,
    ``wncs_ctrl_on_loop``, ``ctrl_restart`` and ``wncs_wired_on_tick`` statement by statement.
    The link parser (which ``wncs_ctrl_on_loop`` also restarts) is not mirrored: the reference
    is given the frames the C accepted.

    Deliberate differences from the Python building blocks, to mirror the C:
    the RTT estimator runs in integer ms with the clamp ``WNCS_RTT_MAX_MS``
    and is sampled with a strictly increasing counter (``RttEstimator.sample``
    insists on increasing times, the C ignores the time, and two frames can
    be handled in the same millisecond); a reply whose ``hold`` exceeds its
    round trip is ignored without consuming the id (``wncs_rtt_on_recv``);
    delays are clamped to the table (pade/dfr: ``TABLE_MAX_MS``) or the ring
    (exact).
    """

    def __init__(self, design: dict, controller: str = ControllerKind.ADAPTIVE_SMITH, delay_model: str | None = None,
                 delay: float | None = None, board="due", setpoint: str = SetpointSource.PROFILE):
        controller = ControllerKind.parse(controller, "controller", EMULATED_CONTROLLERS)
        self.pwm_max = _board_pwm_max(board)
        wired = controller is ControllerKind.WIRED
        res = resolve_loop(design, Role.WIRED if wired else Role.CONTROLLER,
                           ControllerKind.PI if wired else controller, delay_model, delay)
        self.controller = controller
        self.delay_model = res.delay_model
        self.delay = res.delay
        s = self.pwm_max / MODEL_FULL_SCALE
        self.scale = s
        ts = float(design["ts"])
        self.ts = ts
        self.ts_ms = int(round(ts * 1000))
        c = design["controller"]
        self._pi_args = (PIGains.from_ki_ts(float(c["kp"]) * s, float(c["ki_ts"]) * s, ts),
                         float(c["u_min"]) * s, float(c["u_max"]) * s)
        self._pi_kw = dict(anti_windup=c["anti_windup"], integral_threshold=float(c["integral_threshold"]) * s,
                           backcalc_gain=float(c["backcalc_gain"]))
        self.pi = PIController(*self._pi_args, **self._pi_kw)
        self.rps_per_count = float(design["sensor"]["rps_per_count"])
        self.missed_frames_stop = int(design["link"]["missed_frames_stop"])
        self.overdue_ms = int(design["link"].get("overdue_ms", self.ts_ms // 2))
        self.rtt_max_ms = TABLE_MAX_MS
        prof = design["setpoint"]["profile"]
        self._profile = ([int(round(float(t) * 1000)) for t, _ in prof], [float(r) for _, r in prof])
        self._setpoint_source = setpoint
        self._pot_full = pot_full_rps(design)
        self.smith = None
        if controller.predictor:
            pd = design["plant_discrete"]
            num = [float(x) / s for x in pd["num"]]
            tau_max = TABLE_MAX_MS / 1000.0 if self.delay_model.series else None
            tau0 = res.delay if controller.fixed_delay else float(design["delay"]["tau"])
            tau0 = round(tau0 * 1000) / 1000.0    # the C's whole milliseconds
            self.smith = SmithPredictor((num, [float(x) for x in pd["den"]]), self.delay_model, tau0, ts,
                                        tau_max=tau_max)
        self.adaptive = controller.adaptive
        self.init(0)

    # ------------------------------------------------------------------ wncs_ctrl_init / wncs_wired_init
    def init(self, now_ms: int = 0) -> None:
        """Everything at rest, the setpoint profile starting at ``now_ms`` (``wncs_ctrl_init``)."""
        self.pi.reset()
        if self.smith is not None:
            self.smith.reset()
        self.rtt = RttEstimator(self.ts_ms, max_estimate=self.rtt_max_ms)
        self.setpoint = Setpoint(*self._profile, t0_ms=now_ms, source=self._setpoint_source, full=self._pot_full)
        self.last_rx_ms = 0
        self.expect_ms = 0       # full ms here; the C keeps its low 16 bits (the same comparisons)
        self.duty = 0            # the duty in use (of the last control frame sent)
        self.seq = 0
        self.last_sample = 0
        self.have_sample = False
        self.link_up = False
        self.plant_stopped = False
        self.plant_boot = False
        self.sample = 0          # the wired loop's sample counter
        self.last = {}

    @property
    def t0_ms(self) -> int:
        """``millis()`` at the start of the setpoint profile."""
        return self.setpoint.t0_ms

    # ------------------------------------------------------------------ pieces
    def rest(self) -> None:
        """PI and predictor from rest (``ctrl_rest``): at a restart, and while the plant reports STOPPED
        (it applies 0: no wind-up, the model held at rest)."""
        self.pi.reset()
        if self.smith is not None:
            self.smith.reset()

    def restart(self) -> None:
        """Start the loop from rest: PI integral, predictor state, no previous sample."""
        self.rest()
        self.have_sample = False

    def _step(self, sample: int, y_fb: float, now_ms: int, held: bool) -> int:
        """The control frame answering ``sample`` (``ctrl_step``): PI on ``y_fb``, or (``held``: a predicted
        sample, a burst's frame) the duty in use again; the duty."""
        self.last_sample = sample & 0xFF
        self.have_sample = True
        r = self.setpoint.at(now_ms)
        u = float(self.duty)
        if not held:
            u, duty = self.pi.step(r, y_fb)
            self.duty = int(duty)
        self.seq = (self.seq + 1) & 0xFF
        self.rtt.on_send(self.seq, float(now_ms))
        if self.smith is not None:
            self.smith.sent(self.duty)
        self.last.update({"r": r, "u": u, "duty": self.duty, "y_fb": y_fb, "held": held})
        return self.duty

    def on_loop(self, now_ms: int) -> bool:
        """The link watchdog at the end of ``loop()`` (``wncs_ctrl_on_loop``); returns ``link_up``.

        After ``missed_frames_stop`` sample periods without a frame the link is down, and the next
        frame restarts the loop from rest.
        """
        if self.link_up and (int(now_ms) - self.last_rx_ms) > self.missed_frames_stop * self.ts_ms:
            self.link_up = False
        return self.link_up

    def on_sensor(self, sample: int, counts: int, echo: int, hold_ms: int, status: int, now_ms: int) -> int | None:
        """One accepted sensor frame at ``millis() = now_ms`` (``wncs_ctrl_on_sensor``).

        Returns the duty (board counts), or None when nothing is sent (a late frame of a predicted
        sample). Fills :attr:`last` with ``r``, ``y``, ``y_fb`` (rps), ``u`` (the PI output before
        rounding, board counts), ``tau_ms``, ``duty``, ``restarted``, ``predicted``, ``held`` (a
        burst's frame: the duty in use again, no PI step; the C does not log it).
        """
        now_ms = int(now_ms)
        sample &= 0xFF
        stopped = bool(status & _STOPPED)
        boot = bool(status & _BOOT)
        if boot and not self.plant_boot:
            self.link_up = False   # the plant was reset: its samples count from 0 again; restart from rest
        self.plant_boot = boot
        ahead = (sample - self.last_sample) & 0xFF
        y = counts * self.rps_per_count
        if self.link_up and self.have_sample and 0x80 <= ahead <= 0xF0:
            self.last_sample = (sample - 1) & 0xFF   # 16+ samples behind: more than ever predicted; resync
            ahead = 1
        if self.link_up and self.have_sample and (ahead == 0 or ahead > 0xF0):
            # the frame of a sample already predicted: no step; its echo, and the next due (behind + 1) Ts on
            self.last_rx_ms = now_ms
            if hold_ms < HOLD_SATURATED_MS:
                self.rtt.on_recv(echo, float(now_ms), float(hold_ms))
            self.expect_ms = now_ms + self.ts_ms * (((-ahead) & 0xFF) + 1)
            self.last = {"r": 0.0, "y": y, "y_fb": y, "u": 0.0, "tau_ms": int(self.rtt.estimate), "duty": self.duty,
                         "restarted": False, "predicted": False, "held": False}
            return None
        # restart rules
        restarted = False
        if not self.link_up or (stopped and not self.plant_stopped):
            self.restart()  # link back, or the plant has just stopped the motor: start from rest
            restarted = True
        elif stopped:
            self.rest()  # the motor stays stopped (e.g. only the downlink is down): held at rest
        held = self.have_sample and ahead == 1 and now_ms - self.last_rx_ms < (self.ts_ms >> 2)   # a burst's
        self.plant_stopped = stopped
        self.link_up = True
        self.last_rx_ms = now_ms
        if hold_ms < HOLD_SATURATED_MS:  # a saturated hold is no measurement (wncs_ctrl_on_sensor)
            self.rtt.on_recv(echo, float(now_ms), float(hold_ms))
        tau_ms = int(self.rtt.estimate) if held else int(self.rtt.sample(float(now_ms)))
        # Smith predictor
        if self.smith is not None:
            if self.have_sample and ahead > 1:
                # samples neither received nor predicted: the plant held the last duty
                for _ in range(min(ahead - 1, LOST_FRAMES_MAX)):
                    self.smith.feedback(0.0)
            if self.adaptive:
                self.smith.set_tau(tau_ms / 1000.0)
            y_fb = self.smith.feedback(y)
        else:
            y_fb = y
        self.last = {"r": 0.0, "y": y, "y_fb": y_fb, "u": 0.0, "tau_ms": tau_ms, "duty": 0, "restarted": restarted,
                     "predicted": False, "held": held}
        if not held:
            self.expect_ms = now_ms + self.ts_ms
        return self._step(sample, y_fb, now_ms, held)

    def on_time(self, now_ms: int) -> int | None:
        """The overdue check at the top of ``loop()`` (``wncs_ctrl_on_time``): the duty answering the
        predicted sample (the duty in use again; the model steps over the sample, ``last["y"]`` is its
        prediction ``yhat_d``), or None (nothing overdue). :attr:`last` as :meth:`on_sensor`."""
        now_ms = int(now_ms)
        margin = min(max(int(self.rtt.estimate) >> 4, self.overdue_ms), self.ts_ms - 1)   # RTT / 16, bounded
        if not self.link_up or not self.have_sample or now_ms - self.expect_ms < margin:
            return None
        self.expect_ms += self.ts_ms
        tau_ms = int(self.rtt.estimate)
        if self.plant_stopped:
            self.rest()
        y = y_fb = 0.0
        if self.smith is not None:
            if self.adaptive:
                self.smith.set_tau(tau_ms / 1000.0)
            self.smith.feedback(0.0)
            y, y_fb = self.smith.yhat_d, self.smith.yhat
        self.last = {"r": 0.0, "y": y, "y_fb": y_fb, "u": 0.0, "tau_ms": tau_ms, "duty": 0, "restarted": False,
                     "predicted": True, "held": True}
        return self._step((self.last_sample + 1) & 0xFF, y_fb, now_ms, True)

    def on_tick(self, counts: int, now_ms: int) -> int:
        """The wired loop (``wncs_wired_on_tick``): one tick with its encoder count; the duty (board counts)."""
        self.sample = (self.sample + 1) & 0xFF
        y = counts * self.rps_per_count
        r = self.setpoint.at(now_ms)
        u, duty = self.pi.step(r, y)
        duty = int(duty)
        self.last = {"r": r, "y": y, "y_fb": y, "u": u, "tau_ms": 0, "duty": duty, "restarted": False}
        return duty
