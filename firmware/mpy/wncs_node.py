# SPDX-License-Identifier: MIT
"""wncs_node -- the node logic of every role, for MicroPython; the twin of the C role sketches.

Hardware-free: each node class is given the board layer (``wncs_board``: millis, tick, PWM, link
UART, LED) and the design constants (``wncs_design``), so the same code runs on the chip, under
the MicroPython unix port in the emulator, and under CPython in the tests. Behaviour, order of
operations and integer arithmetic follow the C sketches line for line:

``ControllerNode``  event driven (thesis 3.10, 4.3, 4.8): per sensor frame RTT estimator,
                    Smith predictor (if any), PI, control frame; link watchdog.
``PlantNode``       clock driven (thesis 3.10, fig. 3.14): per tick a sensor frame; each control
                    frame applied on arrival; the motor stopped when control stops coming.
``WiredNode``       encoder, PI and PWM on one board (thesis fig. 2.17).
``IdentNode``       random 'potentiometer' duty and logged counts (thesis 2.4.5).
``EchoMaster`` / ``EchoSlave``  the network test of thesis 3.10.1.

Per frame nothing is allocated (frames are encoded into preallocated bytearrays, state lives in
attributes) as long as the integers stay small ints. The control, plant and wired nodes' log line is
stored by the step and sent by ``loop()`` when the USB REPL takes it (``wncs_log.Log``, the C's
wncs_log: a line that finds the previous one unsent is dropped and counted), so a host that stops
reading never holds the loop; the identification and echo nodes ``print`` theirs (every row is data).
No float anywhere.
"""

from array import array

import wncs_fixed
import wncs_protocol as P
from wncs_fixed import ptr32, sat_add  # noqa: F401 (viper's casts)
from wncs_guard import Guard, fault_status, status_fault
from wncs_log import Log
from wncs_pi import PI
from wncs_rtt import RTT
from wncs_variants import ABI_VERSION, DUTY_Q12_MAX, HOLD_SATURATED_MS, LOST_FRAMES_MAX, SETPOINT_POT, SETPOINT_PROFILE

# the real module on MicroPython (its compiler takes @micropython.native by name), the stand-in on CPython
from wncs_fixed import micropython  # noqa: F401

try:
    from micropython import const
except ImportError:   # CPython
    def const(v):
        """Stand-in for micropython.const: the value."""
        return v


__all__ = ["check_design", "units", "speed_from_counts", "crps", "duty_q12", "Setpoint", "StepTime", "ControllerNode", "PlantNode", "WiredNode",
           "IdentNode", "EchoMaster", "EchoSlave"]


def check_design(d):
    """Refuse a wncs_design generated for another design ABI than this runtime's (one line, at start-up)."""
    if d.ABI_VERSION != ABI_VERSION:
        raise ValueError("wncs_design.py is of design ABI v%d, this runtime (lib/) reads v%d: regenerate the project "
                         "with gen-firmware" % (d.ABI_VERSION, ABI_VERSION))


# the unit constants of ``units(d)`` (array('i'), every word >= 0: viper reads them through ptr32)
_K_RPC = const(0)       # rps of one count per sample, RPC_FRAC fractional bits
_K_SHIFT = const(1)     # RPC_FRAC - SIG_FRAC
_K_CLAMP = const(2)     # the largest count converted: SIG_MAX on 16-bit words, every uint16 count on 32
_K_SIG_MAX = const(3)
_K_SIG_FRAC = const(4)
_K_PWM_FULL = const(5)
_K_Q12_MAX = const(6)
_K_WORDS = const(7)


def units(d):
    """The design's encoder scale, signal format and PWM full scale as the words the unit helpers read
    (the C's wncs_node_config_t units, WNCS_K_* of wncs_consts.h), after the fixed-point profile is configured."""
    k = array("i", [0] * _K_WORDS)
    k[_K_RPC] = d.RPC
    k[_K_SHIFT] = d.RPC_FRAC - d.SIG_FRAC
    k[_K_CLAMP] = wncs_fixed.SIG_MAX if wncs_fixed.WORD_BITS == 16 else 0xFFFF
    k[_K_SIG_MAX] = wncs_fixed.SIG_MAX
    k[_K_SIG_FRAC] = d.SIG_FRAC
    k[_K_PWM_FULL] = d.PWM_FULL
    k[_K_Q12_MAX] = DUTY_Q12_MAX
    return k


@micropython.viper
def speed_from_counts(k, counts: int) -> int:
    """Encoder counts of a sample -> speed in the signal format (rps): round(counts RPC / 2^(RPC_FRAC - SIG_FRAC)),
    saturating (wncs_speed_from_counts); ``k``: units(d).

    sig_from_acc with its rounding written out: counts >= 0 and RPC >= 1, so the product is never negative
    and round half away from zero is (v >> n) + bit n-1 of v (wncs_acc_rshift_round). On 16-bit words
    counts <= 2^15 - 1 and RPC < 2^15, so the product stays below 2^30 (a machine word)."""
    c = ptr32(k)
    if counts > c[_K_CLAMP]:
        counts = c[_K_CLAMP]
    v = c[_K_RPC] * counts
    n = c[_K_SHIFT]
    if n > 0:
        v = (v >> n) + ((v >> (n - 1)) & 1)
    if v > c[_K_SIG_MAX]:
        sat_add(1)
        return c[_K_SIG_MAX]
    return v


@micropython.viper
def crps(k, v: int) -> int:
    """A signal in rps x 100 (for the log), rounded half away from zero (wncs_crps); ``k``: units(d)."""
    n = ptr32(k)[_K_SIG_FRAC]
    v = v * 100
    if n == 0:
        return v
    if v >= 0:
        return (v >> n) + ((v >> (n - 1)) & 1)
    m = 0 - v
    return 0 - ((m >> n) + ((m >> (n - 1)) & 1))


@micropython.viper
def duty_q12(k, duty: int) -> int:
    """Board PWM counts -> link duty (Q12 of full scale), rounded (wncs_duty_q12); ``k``: units(d)."""
    c = ptr32(k)
    if duty <= 0:
        return 0
    full = c[_K_PWM_FULL]
    if duty >= full:
        return c[_K_Q12_MAX]
    return (duty * c[_K_Q12_MAX] + (full >> 1)) // full


# the status bits the controller reads per sensor frame, looked up once
_STOPPED = P.STATUS_STOPPED
_BOOT = P.STATUS_BOOT
_MSG_SENSOR = P.MSG_SENSOR


class Setpoint:
    """The setpoint source of the loop roles: 'profile' (repeated), 'pot' (0..200 rps) or 'serial' ("S<rps>")."""

    def __init__(self, board, d):
        self.board = board
        self.d = d
        self.source = d.SETPOINT_SOURCE
        self.serial_sp = 0
        self.serial_acc = -1
        ms = d.PROFILE_MS
        n = len(ms)
        if any(v < 0 for v in d.PROFILE_SIG):   # (so is every word below: a ptr32 load zero-extends on a 64-bit VM)
            raise ValueError("wncs_design.py: the setpoint profile's speeds must be >= 0: regenerate the project")
        # the profile in one word array (viper reads it through ptr32): its origin (millis() at start), the
        # clock's mask (MS_PERIOD - 1: MS_PERIOD itself, 2^30, is a heap int on a 32-bit VM), its period, the
        # entry in use, the last entry, 1 for the profile source; then its n times (ms) and n setpoints
        period = ms[n - 1] + (ms[n - 1] - (ms[n - 2] if n > 1 else 0)) + 1
        profile = 1 if self.source == SETPOINT_PROFILE else 0
        self.w = array("i", [0, board.MS_PERIOD - 1, period, 0, n - 1, profile] + list(ms) + list(d.PROFILE_SIG))

    def start(self, now):
        """The profile's time origin (millis() at setup)."""
        self.w[0] = now

    @micropython.viper
    def value(self, now: int) -> int:
        """The setpoint at millis() = now, signal format."""
        w = ptr32(self.w)
        if w[5]:
            last = w[4]
            t = ((now - w[0]) & w[1]) % w[2]
            i = w[3]
            if t < w[6 + i]:
                i = 0
            while i < last and t >= w[7 + i]:
                i += 1
            w[3] = i
            if t < w[6 + i]:
                return 0
            return w[7 + last + i]
        return int(self.source_value())

    @micropython.native
    def source_value(self):
        """The setpoint of the pot or the serial source, signal format."""
        d = self.d
        if self.source == SETPOINT_POT:
            return (self.board.pot_read_q10() * d.POT_FULL + 511) // 1023
        while True:
            ch = self.board.usb_read_byte()
            if ch < 0:
                break
            if ch == 0x53:  # 'S'
                self.serial_acc = 0
            elif 0x30 <= ch <= 0x39 and 0 <= self.serial_acc < 100000:
                self.serial_acc = self.serial_acc * 10 + (ch - 0x30)
            elif (ch == 10 or ch == 13) and self.serial_acc >= 0:
                # min(acc 2^SIG_FRAC, POT_FULL), compared before the shift (the product stays a small int)
                acc = self.serial_acc
                self.serial_sp = d.POT_FULL if acc > (d.POT_FULL >> d.SIG_FRAC) else acc << d.SIG_FRAC
                self.serial_acc = -1
            else:
                self.serial_acc = -1
        return self.serial_sp


def _tagger(key):
    """The link's tagger under the pair's key (an authenticated link: protocol TAG_LEN != 0), else None."""
    if not P.TAG_LEN:
        return None
    if key is None:
        raise ValueError("the link is authenticated: give the node the pair's key (wncs_key.KEY)")
    from wncs_auth import Tagger

    return Tagger(key)


class StepTime:
    """A node's own step time (wncs_steptime.h): the longest loop() since reset (``max_us``, saturating at
    65535 us) and the loops longer than the design's overrun limit (``overruns``, saturating at 65535), for
    the log's step_max_us and overruns columns. loop() notes its duration once per call (board.micros()
    and board.ticks_diff: time.ticks_us and time.ticks_diff, modulo their period)."""

    def __init__(self, overrun_us):
        self.s = array("i", [0, 0, overrun_us])   # max_us, overruns, the limit: viper words

    def init(self):
        """From reset (wncs_steptime_init)."""
        self.s[0] = 0
        self.s[1] = 0

    @property
    def max_us(self):
        """The longest loop() since reset, us (saturating at 65535)."""
        return self.s[0]

    @property
    def overruns(self):
        """The loops longer than the overrun limit since reset (saturating at 65535)."""
        return self.s[1]

    @micropython.viper
    def note(self, us: int):
        """One loop() of us microseconds (wncs_steptime_note)."""
        s = ptr32(self.s)
        if us > s[0]:
            if us > 65535:
                s[0] = 65535
            else:
                s[0] = us
        if us > s[2] and s[1] < 65535:
            s[1] = s[1] + 1


class ControllerNode:
    """The controller node (controller.cpp.j2): ``setup()`` once, then ``loop()`` forever.

    ``key``: the pair's key (``wncs_key.KEY``) on an authenticated link (wncs_ctrl_set_key).
    """

    def __init__(self, board, d, key=None):
        check_design(d)
        self.board = board
        self.d = d
        self.parser = P.Parser()
        self.tagger = _tagger(key)
        if self.tagger is not None:
            self.parser.auth = self.check_sensor
        # the plant's session and the index of the last authenticated frame and of last_sample, as halves
        self.have_session = 0
        self.s_hi = self.s_lo = 0
        self.ri_hi = self.ri_lo = 0
        self.ai_hi = self.ai_lo = 0
        self.k = units(d)
        self.pi = PI.from_design(d)
        self.rtt = RTT(d.TS_MS, d.RTT_MAX_MS, board.MS_PERIOD)
        self.smith = None
        if d.HAS_SMITH:
            from wncs_smith import SMITH_EXACT, Smith

            if d.SMITH_KIND == SMITH_EXACT:
                table, step, frac = None, 0, 0
            else:
                table, step, frac = d.DELAY_TABLE, d.TABLE_STEP_MS, d.TABLE_FRAC
            self.smith = Smith(d.SMITH_KIND, d.SIG_FRAC, d.PLANT_B, d.PLANT_A, d.PLANT_FRAC, d.TS_MS, table, step, frac,
                               d.TAU_MS)
        self.adaptive = d.ADAPTIVE if self.smith is not None else 0
        self.setpoint = Setpoint(board, d)
        self.frame = bytearray(P.CONTROL_FRAME_LEN)
        self.rx = bytearray(64)
        self.seq = 0
        self.last_sample = 0
        self.have_sample = 0
        self.last_rx_ms = 0
        self.expect_ms = 0         # low 16 bits of millis(), as the C
        self.duty = 0              # the duty in use (of the last control frame sent)
        self.link_up = 0
        self.plant_stopped = 0
        self.plant_fault = 0
        self.plant_boot = 0
        self.mask = board.MS_PERIOD - 1
        self.watchdog_ms = d.MISSED_FRAMES_STOP * d.TS_MS
        self.log = board.LOG
        self.led_on = 0
        self.logger = Log(board, P.LOG_HEADER_CONTROLLER)
        self.steps = StepTime(d.OVERRUN_US)
        # the last sample, for the log and the tests
        self.r = self.y = self.y_fb = self.tau_ms = 0

    def setup(self):
        """setup(): board, link, log header, estimator, start of the profile."""
        b = self.board
        b.init(0, 0)
        self.led_on = 0   # init leaves the LED off
        self.steps.init()
        if self.log:
            self.logger.line(1, 0)   # the header line, sent by loop() like every line
        self.parser.init()
        self.pi.reset()
        self.rtt.init()
        if self.smith is not None:
            self.smith.reset()
        self.setpoint.start(b.millis())

    @micropython.native
    def check_sensor(self, ident, buf):
        """The parser's auth check (wncs_node.c ctrl_auth): a sensor frame's tag, then its index 1..127 past
        the last one accepted of its session (any later one after an outage); another session only when
        its frame says BOOT or the link is down."""
        if ident != P.MSG_SENSOR:
            return P.AUTH_OK
        t = self.tagger
        if not t.check(t.block(buf, 1, P.SENSOR_MAC_LEN), buf, 2 + P.SENSOR_PAYLOAD_LEN):
            return P.AUTH_FORGED
        o = P.SENSOR_OFF_SESSION
        s_lo = buf[o] | (buf[o + 1] << 8)
        s_hi = buf[o + 2] | (buf[o + 3] << 8)
        o = P.SENSOR_OFF_INDEX
        i_lo = buf[o] | (buf[o + 1] << 8)
        i_hi = buf[o + 2] | (buf[o + 3] << 8)
        if self.have_session and s_hi == self.s_hi and s_lo == self.s_lo:
            d_lo = i_lo - self.ri_lo
            d_hi = (i_hi - self.ri_hi - (1 if d_lo < 0 else 0)) & 0xFFFF
            d_lo &= 0xFFFF
            if d_hi == 0 and d_lo == 0:
                return P.AUTH_DUPLICATE
            if (d_hi != 0 or d_lo > 127) if self.link_up else d_hi >= 0x8000:
                return P.AUTH_STALE
        elif self.have_session and self.link_up and not buf[P.SENSOR_OFF_STATUS] & P.STATUS_BOOT:
            return P.AUTH_STALE
        self.have_session = 1
        self.s_hi = s_hi
        self.s_lo = s_lo
        self.ri_hi = i_hi
        self.ri_lo = i_lo
        return P.AUTH_OK

    @micropython.native
    def rest(self):
        """PI and predictor from rest (ctrl_rest): at a restart, and while the plant reports STOPPED."""
        self.pi.reset()
        if self.smith is not None:
            self.smith.reset()

    @micropython.native
    def step(self, sample, y_fb, now, held):
        """The control frame answering sample (sent at once): PI on y_fb, or (held: a predicted sample, a
        burst's frame) the duty in use again; returns the duty."""
        self.last_sample = sample
        self.have_sample = 1
        r = self.setpoint.value(now)
        if held:
            duty = self.duty
        else:
            duty = self.pi.step(r, y_fb)
            self.duty = duty
        seq = (self.seq + 1) & 0xFF
        self.seq = seq
        frame = self.frame
        if self.tagger is not None:   # good for this sample of this boot of the plant only
            P.encode_control(frame, seq, sample, duty_q12(self.k, duty), self.tagger, self.s_hi, self.s_lo,
                             self.ai_hi, self.ai_lo)
        else:
            P.encode_control(frame, seq, sample, duty_q12(self.k, duty))  # answers this sample
        self.board.link_write(frame)
        self.rtt.on_send(seq, now)
        smith = self.smith
        if smith is not None:
            smith.sent(duty)
        self.r = r
        self.y_fb = y_fb
        return duty

    @micropython.native
    def on_sensor(self, sample, counts, echo, hold_ms, status, now):
        """One accepted sensor frame at millis() = now: RTT, predictor, PI, control frame; returns the duty.

        Returns -1 (nothing sent, nothing logged) for a late frame of a predicted sample; a released
        burst's frame is answered with the duty in use and not logged (wncs_ctrl_on_sensor).
        """
        d = self.d
        stopped = status & _STOPPED
        boot = status & _BOOT
        link_up = self.link_up
        if boot and not self.plant_boot:
            link_up = self.link_up = 0   # the plant was reset: its samples count from 0 again; the loop restarts from rest
        self.plant_boot = 1 if boot else 0
        have = self.have_sample
        ahead = (sample - self.last_sample) & 0xFF
        y = speed_from_counts(self.k, counts)
        smith = self.smith
        rtt = self.rtt
        if link_up and have and 0x80 <= ahead <= 0xF0:
            self.last_sample = (sample - 1) & 0xFF   # 16+ samples behind: more than ever predicted; resync
            ahead = 1
        if link_up and have and (ahead == 0 or ahead > 0xF0):
            self.last_rx_ms = now
            if hold_ms < HOLD_SATURATED_MS:
                rtt.on_recv(echo, now, hold_ms)
            self.expect_ms = ((now & 0xFFFF) + d.TS_MS * (((-ahead) & 0xFF) + 1)) & 0xFFFF   # next due (behind + 1) Ts on
            return -1
        if not link_up or (stopped and not self.plant_stopped):
            self.pi.reset()   # rest() without its call: this is the link-up step's path
            if smith is not None:
                smith.reset()
            have = self.have_sample = 0
        elif stopped:
            self.rest()
        held = have and ahead == 1 and ((now - self.last_rx_ms) & self.mask) < (d.TS_MS >> 2)
        self.plant_stopped = 1 if stopped else 0
        self.link_up = 1
        self.last_rx_ms = now
        if hold_ms < HOLD_SATURATED_MS:
            rtt.on_recv(echo, now, hold_ms)
        tau_ms = rtt.estimate_ms if held else rtt.sample(now)
        if smith is not None:
            if have and ahead > 1:
                lost = ahead - 1
                if lost > LOST_FRAMES_MAX:
                    lost = LOST_FRAMES_MAX
                while lost > 0:
                    smith.feedback(0)
                    lost -= 1
            if self.adaptive:
                smith.set_tau(tau_ms)
            y_fb = smith.feedback(y)
        else:
            y_fb = y
        self.y = y
        self.tau_ms = tau_ms
        if self.tagger is not None:   # the answer's tag binds this frame's index
            self.ai_hi = self.parser.sensor_index_hi
            self.ai_lo = self.parser.sensor_index_lo
        if held:   # a burst's frame: the duty in use again, no PI step, not logged
            return self.step(sample, y_fb, now, 1)
        self.expect_ms = ((now & 0xFFFF) + d.TS_MS) & 0xFFFF   # the low 16 bits first: now + Ts may pass 2^30
        duty = self.step(sample, y_fb, now, 0)
        if self.log:   # stored, not sent: loop() sends it (the header again every 256 samples)
            lg = self.logger
            v = lg.v
            v[0] = now
            v[1] = sample
            v[2] = crps(self.k, self.r)
            v[3] = crps(self.k, y)
            v[4] = duty
            v[5] = tau_ms
            v[6] = crps(self.k, y_fb)
            v[7] = self.plant_fault
            st = self.steps.s   # max_us, overruns
            v[8] = st[0]
            v[9] = st[1]
            lg.line(sample == 0, 10)
        return duty

    @micropython.native
    def on_time(self, now):
        """wncs_ctrl_on_time: a sensor frame overdue -> the model steps over its sample, the duty in use
        answers it. Returns the duty, or -1 (nothing overdue)."""
        if not self.link_up or not self.have_sample:
            return -1
        d = self.d
        margin = self.rtt.estimate_ms >> 4   # RTT / 16, within [OVERDUE_MS, Ts - 1]
        if margin < d.OVERDUE_MS:
            margin = d.OVERDUE_MS
        if margin >= d.TS_MS:
            margin = d.TS_MS - 1
        late = (now - self.expect_ms) & 0xFFFF   # the C's (int16_t) difference of the low 16 bits
        if late >= 0x8000:
            late -= 0x10000
        if late < margin:
            return -1
        self.expect_ms = (self.expect_ms + d.TS_MS) & 0xFFFF
        tau_ms = self.rtt.estimate_ms
        if self.plant_stopped:
            self.rest()
        smith = self.smith
        y = y_fb = 0
        if smith is not None:
            if self.adaptive:
                smith.set_tau(tau_ms)
            smith.feedback(0)
            y = smith.yhat_d
            y_fb = smith.yhat
        self.y = y
        self.tau_ms = tau_ms
        if self.tagger is not None:   # the predicted sample's index: the last one answered + 1
            self.ai_lo += 1
            if self.ai_lo > 0xFFFF:
                self.ai_lo = 0
                self.ai_hi = (self.ai_hi + 1) & 0xFFFF
        return self.step((self.last_sample + 1) & 0xFF, y_fb, now, 1)

    @micropython.native
    def loop(self):
        """loop(): the overdue check if no link byte waits, drain the link (one control step per accepted
        sensor frame), then the link watchdog."""
        b = self.board
        t0 = b.micros()   # this loop's own time, noted at its end (StepTime)
        p = self.parser
        rx = self.rx
        log = self.log
        if log:
            self.logger.pump()   # what is pending (setup's header, a line the port did not take at once)
        n = b.link_readinto(rx) or 0   # None: nothing waits
        if n == 0:
            self.on_time(b.millis())   # no byte waiting (it may complete the frame): an overdue frame predicted
        while n > 0:
            i = 0
            while i < n:   # each byte fed in turn (feed_from: one call up to each accepted message)
                i = p.feed_from(rx, i, n)
                if p.msg == _MSG_SENSOR:
                    status = p.sensor_status
                    self.plant_fault = status_fault(status)   # the plant's latched motor fault, logged
                    self.on_sensor(p.sensor_sample, p.sensor_counts, p.sensor_echo, p.sensor_hold_ms, status,
                                   b.millis())
            n = b.link_readinto(rx) or 0   # None: nothing waits
        up = self.link_up
        if up and ((b.millis() - self.last_rx_ms) & self.mask) > self.watchdog_ms:
            self.link_up = 0
            p.init()
            self.led_on = 0
            b.led(0)
        elif up and not self.led_on:   # the LED is written only when it changes: no board call on most loops
            self.led_on = 1
            b.led(1)
        if log:
            self.logger.pump()
        self.steps.note(b.ticks_diff(b.micros(), t0))


class PlantNode:
    """The plant node (plant.cpp.j2). ``key``: the pair's key (``wncs_key.KEY``) on an authenticated link
    (wncs_plant_set_key); the session is the board's, drawn at ``setup()``."""

    def __init__(self, board, d, key=None):
        check_design(d)
        self.board = board
        self.d = d
        self.parser = P.Parser()
        self.tagger = _tagger(key)
        if self.tagger is not None:
            self.parser.auth = self.check_control
        self.s_hi = self.s_lo = 0   # this boot's session, as halves
        self.frame = bytearray(P.SENSOR_FRAME_LEN)
        self.rx = bytearray(64)
        self.guard = Guard(d)
        self.init_state()
        self.deadline_ms = (d.MISSED_FRAMES_STOP + 2) * d.TS_MS
        self.mask = board.MS_PERIOD - 1
        self.log = board.LOG
        self.led_on = 0
        self.logger = Log(board, P.LOG_HEADER_PLANT)
        self.steps = StepTime(d.OVERRUN_US)

    def init_state(self):
        """The state of a plant after reset (wncs_plant_init): no control, no fault. The freshness gate
        (firmware/wncs_fresh.c): sensor frames sent since reset, the oldest sample an answer may still
        answer, control frames refused. The two 32-bit counters of the C gate (uint32_t, wrapping at 2^32
        as there) are each kept as 16-bit halves, so they stay small ints on a 31-bit VM however long the
        node runs; k_hi, k_lo: the sample fresh_find found."""
        self.sent_hi = 0
        self.sent_lo = 0
        self.floor_hi = 0
        self.floor_lo = 0
        self.k_hi = 0
        self.k_lo = 0
        self.refused = 0
        self.echo = 0
        self.missed = 255
        self.stopped = 0
        self.controlled = 0
        self.booting = 8
        self.clamped = 0
        self.applied_ms = 0
        self.bad_seen = 0
        self.duty_q12 = 0
        self.guard.init()

    def fault(self, code):
        """Latch a fault found outside the interlock (FAULT_INIT): duty 0 from now on (wncs_plant_fault)."""
        self.guard.latch(code)
        self.duty_q12 = 0
        self.stopped = 1

    def setup(self):
        """setup(): board with encoder and tick, link, log header (a reset: the state of wncs_plant_init)."""
        self.init_state()
        self.board.init(1, 1)
        self.led_on = 0   # init leaves the LED off
        self.steps.init()
        if self.log:
            self.logger.line(1, 0)   # the header line, sent by loop()
        self.parser.init()
        if self.tagger is not None:
            self.s_hi, self.s_lo = self.board.session()

    @micropython.native
    def apply(self, seq, duty, now):
        """A control frame: duty (Q12) to the PWM at once."""
        q = duty
        self.clamped = 0
        if q > DUTY_Q12_MAX:
            q = DUTY_Q12_MAX
            self.clamped = 1
        self.duty_q12 = q
        self.board.pwm_write_q12(q)
        self.echo = seq
        self.applied_ms = now
        self.missed = 0
        self.stopped = 0
        self.controlled = 1

    @micropython.native
    def fresh_find(self, answer):
        """wncs_fresh_find: 1 and the index (k_hi, k_lo) of the sample a control frame answering sample byte
        ``answer`` answers, or -1 if it was not sent or is more than ANSWER_MAX_AGE samples old; the 32-bit
        arithmetic of the C, modulo 2^32, in 16-bit halves."""
        hi = self.sent_hi
        lo = self.sent_lo
        if hi == 0 and lo == 0:
            return -1
        if lo == 0:           # last = sent - 1
            hi = (hi - 1) & 0xFFFF
            lo = 0xFFFF
        else:
            lo -= 1
        age = ((lo & 0xFF) - answer) & 0xFF
        if (hi == 0 and age > lo) or age > self.d.ANSWER_MAX_AGE:
            return -1
        lo -= age             # k = last - age
        if lo < 0:
            lo += 0x10000
            hi = (hi - 1) & 0xFFFF
        self.k_hi = hi
        self.k_lo = lo
        return 1

    @micropython.native
    def fresh_accept(self, answer):
        """wncs_fresh_accept: 1 if a control frame answering sample byte ``answer`` may be applied now.

        It must answer one of the last ANSWER_MAX_AGE samples sent, newer than the last one answered
        and sent after the last failsafe stop (k < floor as 32-bit unsigned numbers, as the C compares).
        """
        if self.fresh_find(answer) < 0:
            return 0
        hi = self.k_hi
        lo = self.k_lo
        if hi < self.floor_hi or (hi == self.floor_hi and lo < self.floor_lo):
            return 0
        lo += 1               # floor = k + 1
        if lo > 0xFFFF:
            lo = 0
            hi = (hi + 1) & 0xFFFF
        self.floor_hi = hi
        self.floor_lo = lo
        return 1

    @micropython.native
    def check_control(self, ident, buf):
        """The parser's auth check (wncs_node.c plant_auth): a control frame's tag must be that of this boot's
        session and the index of the sample it answers; a sample not sent or too old cannot be answered."""
        if ident != P.MSG_CONTROL:
            return P.AUTH_OK
        if self.fresh_find(buf[P.CONTROL_OFF_ANSWER]) < 0:
            return P.AUTH_STALE
        t = self.tagger
        n = t.put32(t.put32(t.block(buf, 1, 1 + P.CONTROL_PAYLOAD_LEN), self.s_hi, self.s_lo), self.k_hi, self.k_lo)
        return P.AUTH_OK if t.check(n, buf, 2 + P.CONTROL_PAYLOAD_LEN) else P.AUTH_FORGED

    @micropython.native
    def failsafe_stop(self):
        """The link watchdog's stop: duty 0, STOPPED; a restart needs an answer to a sample sent from now on, and
        the parser and its counters start again (a rebooted controller restarts its seq)."""
        self.board.pwm_write_q12(0)
        self.duty_q12 = 0
        self.stopped = 1
        self.floor_hi = self.sent_hi
        self.floor_lo = self.sent_lo
        self.parser.init()
        self.refused = 0
        self.bad_seen = 0

    @micropython.native
    def on_tick(self, counts, now):
        """One tick Ts: watchdog, then the sensor frame of the sample."""
        self.board.feed()   # the hardware watchdog: fed by the control path only
        d = self.d
        c = self.parser.counters
        held = (now - self.applied_ms) & self.mask
        bad = c[P.C_BAD_CRC] + c[P.C_RESYNC] + c[P.C_DUPLICATE] + c[P.C_STALE] + self.refused
        if P.TAG_LEN:
            bad += c[P.C_FORGED]   # a frame with a wrong tag: someone without the key, flagged
        if self.missed < 255:
            self.missed += 1
        if self.missed > d.MISSED_FRAMES_STOP and self.controlled and not self.stopped:
            self.failsafe_stop()
            bad = 0
        fault = self.guard.tick(self.duty_q12, counts)
        if fault and (self.duty_q12 != 0 or not self.stopped):
            self.board.pwm_write_q12(0)   # motor interlock: a sensor fault stops the motor, latched
            self.duty_q12 = 0
            if not self.stopped:
                self.stopped = 1
                self.floor_hi = self.sent_hi
                self.floor_lo = self.sent_lo
        s = self.sent_lo & 0xFF
        status = ((P.STATUS_STOPPED if self.stopped else 0) | (P.STATUS_ENC_OVERFLOW if counts == 0xFFFF else 0)
                  | (P.STATUS_DUTY_CLAMPED if self.clamped else 0) | (P.STATUS_LINK_ERRORS if bad != self.bad_seen else 0)
                  | (P.STATUS_BOOT if self.booting else 0) | fault_status(fault))
        self.bad_seen = bad
        if self.booting:
            self.booting -= 1
        if self.tagger is not None:   # the session and this sample's 32-bit index, under the tag
            P.encode_sensor(self.frame, s, counts, self.echo, 255 if held > 255 else held, status, self.s_hi,
                            self.s_lo, self.sent_hi, self.sent_lo, self.tagger)
        else:
            P.encode_sensor(self.frame, s, counts, self.echo, 255 if held > 255 else held, status)
        self.board.link_write(self.frame)
        self.sent_lo += 1     # sent += 1, modulo 2^32
        if self.sent_lo > 0xFFFF:
            self.sent_lo = 0
            self.sent_hi = (self.sent_hi + 1) & 0xFFFF
        if self.log:   # stored, not sent: loop() sends it
            lg = self.logger
            v = lg.v
            v[0] = now
            v[1] = s
            v[2] = counts
            v[3] = self.duty_q12 * d.PWM_FULL // DUTY_Q12_MAX
            v[4] = self.missed
            v[5] = fault
            v[6] = self.board.glitches()
            st = self.steps.s   # max_us, overruns
            v[7] = st[0]
            v[8] = st[1]
            lg.line(s == 0, 9)

    @micropython.native
    def loop(self):
        """loop(): the tick, then the link (each control frame applied on arrival), then the LED."""
        b = self.board
        t0 = b.micros()   # this loop's own time, noted at its end (StepTime)
        p = self.parser
        if self.log:
            self.logger.pump()   # what is pending (setup's header, a line the port did not take at once)
        counts = b.tick_take()
        now = b.millis()
        if counts >= 0:
            self.on_tick(counts, now)
        elif self.controlled and not self.stopped and ((now - self.applied_ms) & self.mask) > self.deadline_ms:
            # the failsafe by time, whatever the ticks do (a soft timer held back by a blocking call): one sample
            # after the tick count's deadline, so that on time the two agree and the tick count stops first
            self.failsafe_stop()
        rx = self.rx
        n = b.link_readinto(rx) or 0   # None: nothing waits
        while n > 0:
            i = 0
            while i < n:   # each byte fed in turn (feed_from: one call up to each accepted message)
                if self.stopped:   # (it changes on an accepted message only, where feed_from returns)
                    p.have_seq[P.MSG_CONTROL] = 0  # stopped, the answer gate alone decides (wncs_parser_forget)
                i = p.feed_from(rx, i, n)
                if p.msg == P.MSG_CONTROL and not self.guard.fault:   # a latched fault: never applied
                    if self.fresh_accept(p.control_answer):
                        self.apply(p.control_seq, p.control_duty, b.millis())
                    else:
                        self.refused += 1  # answers an old sample: never actuate on it
            n = b.link_readinto(rx) or 0   # None: nothing waits
        on = 1 if (self.controlled and not self.stopped) else 0
        if on != self.led_on:   # the LED is written only when it changes: no board call on most loops
            self.led_on = on
            b.led(on)
        if self.log:
            self.logger.pump()
        self.steps.note(b.ticks_diff(b.micros(), t0))


class WiredNode:
    """The single-board loop (wired.cpp.j2)."""

    def __init__(self, board, d):
        check_design(d)
        self.board = board
        self.d = d
        self.k = units(d)
        self.pi = PI.from_design(d)
        self.setpoint = Setpoint(board, d)
        self.guard = Guard(d)
        self.duty_q12 = 0
        self.sample = 0
        self.logger = Log(board, P.LOG_HEADER_WIRED)
        self.steps = StepTime(d.OVERRUN_US)

    def setup(self):
        """setup(): board with encoder and tick, log header, profile start (a reset: no fault)."""
        self.sample = 0
        self.duty_q12 = 0
        self.guard.init()
        self.board.init(1, 1)
        self.steps.init()
        self.logger.line(1, 0)   # the header line, sent by loop()
        self.pi.reset()
        self.setpoint.start(self.board.millis())

    @micropython.native
    def loop(self):
        """loop(): on each tick encoder -> PI -> PWM, and the log line."""
        b = self.board
        t0 = b.micros()   # this loop's own time, noted at its end (StepTime)
        d = self.d
        self.logger.pump()   # what is pending (setup's header, a line the port did not take at once)
        counts = b.tick_take()
        if counts >= 0:
            b.feed()   # the hardware watchdog: fed by the control path only
            now = b.millis()
            y = speed_from_counts(self.k, counts)
            r = self.setpoint.value(now)
            fault = self.guard.tick(self.duty_q12, counts)
            if fault:
                self.pi.reset()   # motor interlock: duty 0, latched, no wind-up behind it
                duty = 0
                q = 0
            else:
                duty = self.pi.step(r, y)
                q = duty_q12(self.k, duty)
            self.duty_q12 = q
            b.pwm_write_q12(q)
            s = self.sample
            self.sample = (s + 1) & 0xFF
            lg = self.logger   # stored, not sent: sent below, when the port takes it
            v = lg.v
            v[0] = now
            v[1] = s
            v[2] = crps(self.k, r)
            v[3] = crps(self.k, y)
            v[4] = duty
            v[5] = fault
            v[6] = b.glitches()
            st = self.steps.s   # max_us, overruns
            v[7] = st[0]
            v[8] = st[1]
            lg.line(s == 0, 9)
        self.logger.pump()
        self.steps.note(b.ticks_diff(b.micros(), t0))


class IdentNode:
    """The identification-data node (ident.cpp.j2): xorshift32 'potentiometer', duty and counts logged."""

    def __init__(self, board, d):
        check_design(d)
        self.board = board
        self.d = d
        self.rng = 2463534242
        self.hold = 0
        self.level = 0
        self.duty = 0
        self.sample = 0

    def xorshift32(self):
        """The C generator, modulo 2^32."""
        x = self.rng
        x ^= (x << 13) & 0xFFFFFFFF
        x ^= x >> 17
        x ^= (x << 5) & 0xFFFFFFFF
        self.rng = x
        return x

    def setup(self):
        """setup(): board with encoder and tick, log header."""
        self.board.init(1, 1)
        print(P.LOG_HEADER_IDENT)

    @micropython.native
    def loop(self):
        """loop(): per tick, log the sample just ended, then the next duty."""
        b = self.board
        d = self.d
        counts = b.tick_take()
        if counts >= 0:
            b.feed()   # the hardware watchdog: fed by the control path only
            now = b.millis()
            s = self.sample
            if s == 0:
                print(P.LOG_HEADER_IDENT)
            self.sample = (s + 1) & 0xFF
            print(now, s, self.duty, counts, sep=",")
            if self.hold == 0:
                self.level = self.xorshift32() >> 24
                self.hold = 200 // d.TS_MS + self.xorshift32() % (1800 // d.TS_MS + 1)
            self.hold -= 1
            self.duty = self.level
            b.pwm_write_q12((self.duty * DUTY_Q12_MAX + 127) // 255)


class EchoMaster:
    """Network test node 1 (echo_master.cpp.j2): 1..150 every Ts, each echo logged with its round trip."""

    def __init__(self, board, d):
        check_design(d)
        self.board = board
        self.d = d
        self.sent_ms = [0] * 151
        self.next_value = 1
        self.last_sent = 0
        self.one = bytearray(1)
        self.rx = bytearray(64)

    def setup(self):
        """setup(): tick, link, log header."""
        self.board.init(0, 1)
        print(P.LOG_HEADER_ECHO_MASTER)

    @micropython.native
    def loop(self):
        """loop(): send on the tick, log what comes back."""
        b = self.board
        if b.tick_take() >= 0:
            now = b.millis()
            v = self.next_value
            self.sent_ms[v] = now
            self.one[0] = v
            b.link_write(self.one)
            self.last_sent = v
            self.next_value = 1 if v >= 150 else v + 1
        rx = self.rx
        n = b.link_readinto(rx) or 0   # None: nothing waits
        while n > 0:
            for i in range(n):
                v = rx[i]
                now = b.millis()
                if 1 <= v <= 150 and self.sent_ms[v] != 0:
                    print(now, self.last_sent, v, (now - self.sent_ms[v]) & (b.MS_PERIOD - 1), sep=",")
                else:
                    print(now, self.last_sent, v, -1, sep=",")
            n = b.link_readinto(rx) or 0   # None: nothing waits


class EchoSlave:
    """Network test node 2 (echo_slave.cpp.j2): echoes every byte."""

    def __init__(self, board, d):
        check_design(d)
        self.board = board
        self.rx = bytearray(64)

    def setup(self):
        """setup(): link only."""
        self.board.init(0, 0)

    @micropython.native
    def loop(self):
        """loop(): write back what was read."""
        b = self.board
        n = b.link_readinto(self.rx) or 0   # None: nothing waits
        while n > 0:
            b.link_write_n(self.rx, n)
            n = b.link_readinto(self.rx) or 0   # None: nothing waits
