# SPDX-License-Identifier: MIT
"""A small ``machine`` shim for the MicroPython unix port: what the generated wncs_board.py uses.

The emulator (wncs_emu.py) puts this folder first on sys.path, so ``import machine`` in the
generated board layer finds these classes instead of the chip's. Pins remember their IRQ
handler, the PWM its duty_u16, the UARTs are byte FIFOs (RX pushed by the emulator, TX
collected per write call), the Timer keeps its callback for the emulator to call every Ts,
ADC.read_u16 returns what the emulator set, the WDT remembers when it was last fed (in the
emulator's ms, ``time.NOW``). A UART given ``set_fail(True)`` raises OSError as a failing driver does.
On the 32-bit VM the UART's FIFOs are its C ``wncs_shim.Fifo``, and Pin.value and PWM.duty_u16 its C
``wncs_shim.PinValue`` and ``PwmDuty``, as the board's driver is C.
Nothing allocates after construction, so the allocation check of the node's step measures the node.
"""

import time

__all__ = ["Pin", "PWM", "UART", "Timer", "ADC", "WDT", "disable_irq", "enable_irq", "idle", "reset", "freq"]

try:  # the board's UART copies in C: here a viper loop, so that a step's cost is the node's, not the shim's
    import micropython

    @micropython.viper
    def _copy(dst, d0: int, src, s0: int, n: int):
        d = ptr8(dst)  # noqa: F821 (viper's cast)
        s = ptr8(src)  # noqa: F821
        i = 0
        while i < n:
            d[d0 + i] = s[s0 + i]
            i += 1
except ImportError:  # CPython
    def _copy(dst, d0, src, s0, n):
        dst[d0:d0 + n] = src[s0:s0 + n]

try:  # a VM with wncs_shim (the 32-bit VM): the UART's FIFOs, Pin.value and PWM.duty_u16 in C, as the board's are
    from wncs_shim import Fifo as _Fifo, PinValue as _PinValue, PwmDuty as _PwmDuty
except ImportError:   # the unix port, CPython
    _Fifo = _PinValue = _PwmDuty = None

_pins = {}
_uarts = {}
_timers = []
_analog = {}
_wdts = []


def disable_irq():
    return 0


def enable_irq(state):
    return None


def idle():
    return None


def reset():
    raise SystemExit("machine.reset()")


def freq(*args):
    return 125000000


class Pin:
    IN = 0
    OUT = 1
    OPEN_DRAIN = 2
    PULL_UP = 1
    PULL_DOWN = 2
    IRQ_RISING = 1
    IRQ_FALLING = 2

    def __init__(self, ident, mode=-1, pull=-1, value=None):
        self.ident = ident
        self.mode = mode
        self.v = 0 if value is None else value
        self.handler = None
        self.trigger = 0
        self.hard = False
        if _PinValue is not None:
            self.value = _PinValue(self, self.v)   # value() in C, the level held there (the method's rule)
        _pins[ident] = self

    def irq(self, handler=None, trigger=1, hard=False):
        self.handler = handler
        self.trigger = trigger
        self.hard = hard

    def value(self, v=None):
        if v is None:
            return self.v
        self.v = 1 if v else 0

    def on(self):
        self.value(1)

    def off(self):
        self.value(0)


class PWM:
    def __init__(self, pin, freq=1000, duty_u16=0):
        self.pin = pin
        self.f = freq
        self.duty = duty_u16
        self.writes = 0
        if _PwmDuty is not None:
            self.duty_u16 = _PwmDuty(self)   # duty_u16() in C (the same rule as the method below)

    def duty_u16(self, v=None):
        if v is None:
            return self.duty
        if not 0 <= v <= 65535:
            raise ValueError("duty_u16 must be 0..65535")
        self.duty = v
        self.writes += 1

    def freq(self, f=None):
        if f is None:
            return self.f
        self.f = f

    def deinit(self):
        self.duty = 0


class UART:
    RX_CAP = 4096
    TX_CAP = 16384
    MAX_CHUNKS = 256

    def __init__(self, ident, baudrate=9600, **kw):
        self.ident = ident
        self.baudrate = baudrate
        self.rx_head = 0
        self.rx_tail = 0
        self.tx_len = 0
        self.n_chunks = 0
        self.fail = False
        _uarts[ident] = self
        if _Fifo is None:
            self.rx = bytearray(UART.RX_CAP)
            self.tx = bytearray(UART.TX_CAP)
            self.ends = [0] * UART.MAX_CHUNKS
        else:   # the same methods, the C FIFO's (bound once: no allocation per call)
            f = _Fifo(ident, UART.RX_CAP, UART.TX_CAP, UART.MAX_CHUNKS)
            self.any = f.any
            self.readinto = f.readinto
            self.write = f.write
            self.push = f.push
            self.take = f.take
            self.clear_tx = f.clear_tx
            self.tx_pending = f.tx_pending
            self.set_fail = f.set_fail

    def init(self, baudrate=9600, **kw):
        self.baudrate = baudrate

    # -- the emulator's side
    def push(self, data):
        """RX bytes arrive (emulator)."""
        n = self.rx_tail - self.rx_head
        if self.rx_head:
            _copy(self.rx, 0, self.rx, self.rx_head, n)
            self.rx_head = 0
            self.rx_tail = n
        m = len(data)
        if m > UART.RX_CAP - self.rx_tail:
            m = UART.RX_CAP - self.rx_tail
        _copy(self.rx, self.rx_tail, data, 0, m)
        self.rx_tail += m

    def set_fail(self, flag):
        """From now on any() and readinto() raise OSError (EIO), as a failing driver does (emulator)."""
        self.fail = bool(flag)

    def tx_pending(self):
        """TX bytes written since the last take (emulator)."""
        return self.tx_len

    def clear_tx(self):
        """Forget the TX bytes written (emulator)."""
        self.tx_len = 0
        self.n_chunks = 0

    def take(self):
        """(tx bytes, chunk end offsets) written since the last take (emulator)."""
        out = bytes(self.tx[:self.tx_len])
        ends = self.ends[:self.n_chunks]
        self.tx_len = 0
        self.n_chunks = 0
        return out, ends

    # -- the node's side
    def any(self):
        if self.fail:
            raise OSError(5, "UART %d failed" % self.ident)   # EIO
        return self.rx_tail - self.rx_head

    def readinto(self, buf, nbytes=-1):
        if self.fail:
            raise OSError(5, "UART %d failed" % self.ident)   # EIO
        n = self.rx_tail - self.rx_head
        if n <= 0:
            return None
        m = len(buf) if nbytes < 0 else nbytes
        if n > m:
            n = m
        h = self.rx_head
        _copy(buf, 0, self.rx, h, n)
        self.rx_head = h + n
        if self.rx_head == self.rx_tail:
            self.rx_head = 0
            self.rx_tail = 0
        return n

    def write(self, data):
        t = self.tx_len
        m = len(data)
        if m > UART.TX_CAP - t:
            m = UART.TX_CAP - t
        _copy(self.tx, t, data, 0, m)
        t += m
        self.tx_len = t
        if self.n_chunks < UART.MAX_CHUNKS:
            self.ends[self.n_chunks] = t
            self.n_chunks += 1
        return len(data)


class Timer:
    PERIODIC = 1
    ONE_SHOT = 0

    #: False: firmware without hard timer callbacks (init(hard=...) raises TypeError, as there)
    HARD_SUPPORTED = [True]

    def __init__(self, ident=-1, **kw):
        self.ident = ident
        self.callback = None
        self.period = 0
        self.hard = False
        _timers.append(self)
        if kw:
            self.init(**kw)

    def init(self, mode=1, period=-1, freq=-1, callback=None, **kw):
        if kw and (set(kw) != {"hard"} or not Timer.HARD_SUPPORTED[0]):
            raise TypeError("unexpected keyword argument")
        self.period = period
        self.callback = callback
        self.hard = bool(kw.get("hard", False))

    def deinit(self):
        self.callback = None


class WDT:
    """The hardware watchdog: armed once, never stopped; ``expired(now)`` says whether it would have reset."""

    def __init__(self, id=0, timeout=5000):
        self.timeout = timeout
        self.fed = time.NOW[0]
        self.feeds = 0
        _wdts.append(self)

    def feed(self):
        self.fed = time.NOW[0]
        self.feeds += 1

    def expired(self, now):
        return now - self.fed > self.timeout


class ADC:
    def __init__(self, pin):
        self.pin = pin.ident if isinstance(pin, Pin) else pin

    def read_u16(self):
        return _analog.get(self.pin, 0)
