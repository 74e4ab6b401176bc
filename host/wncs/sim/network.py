"""Bluetooth (HC-05 SPP) link model used by the host emulator.

The thesis closes the speed loop over a Bluetooth serial link (section 3.10):
a clock-driven plant node sends a frame every ``Ts = 20 ms`` to an
event-driven controller node, which answers at once. Section 3.10.1 measures
the link: point-to-point, the round trip is "80 ms most of the times" with no
loss; with two intermediate nodes it varies, "typically between 160 ms to 400
ms" (also fig. 4.7, section 4.8.1); larger delays were added in software
(240, 300, 400 ms, section 3.11). Section 3.11.1 shows bit errors when the
Uno's software serial port is used.

This module models one direction of that link as a :class:`Channel` and the
pair as a :class:`Network`. The co-simulation pushes frames with
:meth:`Channel.send` and pulls deliveries with :meth:`Channel.pop_until`;
:meth:`Channel.next_arrival` lets an event-driven simulation jump to the next
delivery. Everything random is drawn from numpy Generators, so a run is
reproducible from one seed.

Timing of a frame of ``n`` bytes sent at ``t`` (all times in s)::

    ser       = n * bits_per_byte / baud            # 10 bits a byte, 8N1
    t_dep     = t, or the end of the outage if t falls in a 'hold' outage
    d         = delay model drawn at t_dep          # radio + stack latency
    t_arrival = max(t_dep + ser + d, previous t_arrival + ser)

The second term keeps the stream FIFO (an SPP stream never reorders) and
spaces back-to-back frames by their serialisation time. ``t_arrival`` is the
arrival of the frame's last byte; frames are delivered whole.

Conventions (where the thesis is silent)
----------------------------------------
- A delay figure (a preset's, a trace's) is the radio/stack latency without
  UART serialisation, which is added at the configured baud on each
  direction. The thesis measured with one-byte messages, whose serialisation
  (87 us at 115200) is negligible; an 8-byte frame adds 694 us each way, and a
  lower baud adds more, as it would on the bench.
- As in the thesis (``tau`` is the whole loop delay), a preset's delay figure
  is the round trip; each preset's docstring states how it is split between
  uplink (plant -> controller) and downlink (controller -> plant).
- A lost frame (``loss``, or sent during a 'drop' outage) does not occupy the
  receive FIFO.
- Outages act on frames by their send time: frames already in flight when an
  outage starts are delivered normally. ``hold`` (the default, what a reliable
  SPP stream does) delays frames sent during an outage until it ends and then
  delivers them back to back; ``drop`` loses them.
- Bit errors and byte drops are decided per byte when the frame is sent, so
  the receiver's CRC and resynchronisation logic sees corrupted or shortened
  frames; the frame keeps its timing (the bytes were clocked out).
- Faults an SPP stream should not show but a buggy stack, a relay or a
  replaying attacker can produce, to test the receivers' sequence logic:
  ``dup`` delivers a frame a second time right behind itself (it occupies the
  FIFO for another frame time); ``reorder`` holds a frame back and delivers
  it right behind the *next* frame sent in that direction (a swap; a frame
  held at the end of a run is never delivered). Neither changes the delays,
  losses or bit errors drawn for the other frames.
- Scheduled blackouts (``+blackout=START:LEN``) are outages at a given time,
  in one or both directions; in ``hold`` mode what was sent during them is
  released as one back-to-back burst at their end (the stale burst a
  receiver must not act on).
"""

from __future__ import annotations

import bisect
import csv
import math
import os
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from wncs.errors import WncsError
from wncs.fileio import read_text
from wncs.registry import LinkDirection, NetworkPreset

__all__ = [
    "DelayModel",
    "FixedDelay",
    "UniformDelay",
    "JitterDelay",
    "NormalDelay",
    "RandomWalkDelay",
    "TraceDelay",
    "Outage",
    "FrameRecord",
    "Channel",
    "Network",
    "load_trace",
    "network_from_spec",
    "PRESETS",
    "MODIFIERS",
    "BITS_PER_BYTE",
    "P2P_RTT",
    "P2P_JITTER",
    "RELAY_RTT",
    "RELAY_STEP_STD",
]

#: UART frame of one byte: start bit, 8 data bits, stop bit (8N1).
BITS_PER_BYTE = 10

#: Preset names accepted by :func:`network_from_spec` (besides a trace path).
PRESETS = (*NetworkPreset.values(), "fixed:S", "PATH.csv")

#: Modifiers accepted by :func:`network_from_spec`, appended with ``+``.
MODIFIERS = ("loss=P", "ber=P", "bytedrop=P", "dup=P", "reorder=P", "outage=RATE:MEAN_S[:hold|drop]",
             "blackout=START:LEN[:hold|drop][:up|down|both]")

_SEND_MATCH_TOL = 1e-9  # s: a query within this of a send time refers to that frame


def _rng(rng) -> np.random.Generator:
    """A Generator from a Generator, a seed, a SeedSequence or None."""
    return np.random.default_rng(rng)


def _child(rng: np.random.Generator) -> np.random.Generator:
    """An independent Generator seeded from ``rng`` (works on numpy >= 1.24)."""
    return np.random.default_rng(int(rng.integers(0, 2**63 - 1)))


def _check_num(name: str, value, lo=None, hi=None, lo_open=False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise WncsError(f"{name} must be a number (got {value!r})") from None
    if not math.isfinite(v):
        raise WncsError(f"{name} must be a finite number (got {value!r})")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise WncsError(f"{name} must be {'>' if lo_open else '>='} {lo} (got {value!r})")
    if hi is not None and v > hi:
        raise WncsError(f"{name} must be <= {hi} (got {value!r})")
    return v


def _ms(x: float) -> str:
    return f"{x * 1e3:g} ms"


# --------------------------------------------------------------------------- delay models


class DelayModel:
    """One-way latency of the radio link (without serialisation), in s.

    Subclasses implement :meth:`draw` (the latency of a frame leaving at
    ``t``; may be random) and :meth:`nominal` (the noise-free latency at ``t``:
    the path for a random walk or a trace, the centre for i.i.d. jitter).
    Calls must come in non-decreasing ``t`` only where a subclass says so.
    """

    def draw(self, t: float) -> float:
        """Latency of a frame leaving at ``t`` (s)."""
        raise NotImplementedError

    def nominal(self, t: float) -> float:
        """Noise-free latency at ``t`` (s)."""
        raise NotImplementedError

    def describe(self) -> str:
        """One-line description."""
        raise NotImplementedError


class FixedDelay(DelayModel):
    """Constant latency ``delay`` (s)."""

    def __init__(self, delay: float):
        self.delay = _check_num("fixed delay", delay, lo=0.0)

    def draw(self, t: float) -> float:
        return self.delay

    def nominal(self, t: float) -> float:
        return self.delay

    def describe(self) -> str:
        return f"fixed {_ms(self.delay)}"


class UniformDelay(DelayModel):
    """I.i.d. latency, uniform on ``[lo, hi]`` (s) per frame; nominal ``(lo + hi) / 2``."""

    def __init__(self, lo: float, hi: float, rng=None):
        self.lo = _check_num("uniform delay lo", lo, lo=0.0)
        self.hi = _check_num("uniform delay hi", hi, lo=self.lo)
        self.rng = _rng(rng)

    def draw(self, t: float) -> float:
        return float(self.rng.uniform(self.lo, self.hi))

    def nominal(self, t: float) -> float:
        return 0.5 * (self.lo + self.hi)

    def describe(self) -> str:
        return f"uniform {_ms(self.lo)}..{_ms(self.hi)}"


class JitterDelay(DelayModel):
    """``base`` latency plus i.i.d. normal jitter of std ``std`` (s), clipped to ``[lo, hi]``.

    The nominal latency is ``base.nominal(t)`` (the jitter's centre, before
    clipping).
    """

    def __init__(self, base: DelayModel, std: float, rng=None, lo: float = 0.0, hi: float = math.inf):
        self.base = base
        self.std = _check_num("jitter std", std, lo=0.0)
        self.lo = _check_num("jitter clip lo", lo, lo=0.0)
        self.hi = float(hi)
        if not self.hi >= self.lo:
            raise WncsError(f"jitter clip hi must be >= lo (got lo={lo!r}, hi={hi!r})")
        self.rng = _rng(rng)

    def draw(self, t: float) -> float:
        x = self.base.draw(t)
        if self.std:
            # normals drawn in blocks: one numpy call per 1024 frames instead of one per frame
            buf = getattr(self, "_normals", None)
            if buf is None or self._next >= len(buf):
                self._normals = buf = self.rng.standard_normal(1024).tolist()
                self._next = 0
            x += self.std * buf[self._next]
            self._next += 1
        return min(max(x, self.lo), self.hi)

    def nominal(self, t: float) -> float:
        return self.base.nominal(t)

    def describe(self) -> str:
        return f"{self.base.describe()} + normal jitter std {_ms(self.std)}"


class NormalDelay(JitterDelay):
    """I.i.d. normal latency ``N(mean, std^2)`` per frame, clipped at 0 (s)."""

    def __init__(self, mean: float, std: float, rng=None):
        super().__init__(FixedDelay(mean), std, rng, lo=0.0)
        self.mean = self.base.delay

    def describe(self) -> str:
        return f"normal {_ms(self.mean)} std {_ms(self.std)}"


class RandomWalkDelay(DelayModel):
    """Bounded random walk of the latency, reflected into ``[lo, hi]`` (s).

    On a grid of step ``dt`` the walk moves by
    ``reversion * (centre - x) * dt + step_std * sqrt(dt) * N(0, 1)`` and is
    folded back into ``[lo, hi]`` (reflection); between grid points it is
    interpolated linearly, so :meth:`draw` and :meth:`nominal` are the same
    deterministic function of ``t``. ``step_std`` is the std of the change over
    one second (s per sqrt(s)); with ``reversion = 0`` the walk is a reflected
    Brownian motion whose stationary law is uniform on ``[lo, hi]`` and which
    crosses the range in about ``((hi - lo) / step_std) ** 2`` seconds.
    ``start`` defaults to a uniform draw (the stationary law), so there is no
    transient. The path is generated lazily from ``rng`` on the fixed grid,
    so it does not depend on the order or density of the queries: one object
    may be shared by both directions of a link. ``t < 0`` is held at the start.
    """

    _CHUNK = 1024

    def __init__(self, lo: float, hi: float, step_std: float, *, start: float | None = None,
                 reversion: float = 0.0, dt: float = 0.01, rng=None):
        self.lo = _check_num("random walk lo", lo, lo=0.0)
        self.hi = _check_num("random walk hi", hi, lo=self.lo)
        self.step_std = _check_num("random walk step_std", step_std, lo=0.0)
        self.reversion = _check_num("random walk reversion", reversion, lo=0.0)
        self.dt = _check_num("random walk dt", dt, lo=0.0, lo_open=True)
        self.rng = _rng(rng)
        x0 = float(self.rng.uniform(self.lo, self.hi)) if start is None else _check_num(
            "random walk start", start, lo=self.lo, hi=self.hi)
        self._path = [x0]

    def _fold(self, x: float) -> float:
        span = self.hi - self.lo
        if span == 0.0:
            return self.lo
        y = (x - self.lo) % (2.0 * span)
        return self.lo + (2.0 * span - y if y > span else y)

    def _extend(self, n_needed: int) -> None:
        centre = 0.5 * (self.lo + self.hi)
        sig = self.step_std * math.sqrt(self.dt)
        k = self.reversion * self.dt
        span = self.hi - self.lo
        while len(self._path) < n_needed:
            noise = sig * self.rng.standard_normal(self._CHUNK)
            if k == 0.0 and span > 0.0:
                # without mean reversion the reflected walk is the folded free walk: one numpy pass
                free = getattr(self, "_free", self._path[0]) + np.cumsum(noise)
                self._free = float(free[-1])
                y = np.mod(free - self.lo, 2.0 * span)
                self._path.extend((self.lo + np.where(y > span, 2.0 * span - y, y)).tolist())
                continue
            x = self._path[-1]
            for e in noise:
                x = self._fold(x + k * (centre - x) + float(e))
                self._path.append(x)

    def nominal(self, t: float) -> float:
        if t <= 0.0:
            return self._path[0]
        u = t / self.dt
        i = int(u)  # t > 0 here: int() is floor
        if i + 2 > len(self._path):
            self._extend(i + 2)
        f = u - i
        return (1.0 - f) * self._path[i] + f * self._path[i + 1]

    def draw(self, t: float) -> float:
        return self.nominal(t)

    def describe(self) -> str:
        return f"random walk {_ms(self.lo)}..{_ms(self.hi)} (step std {_ms(self.step_std)}/sqrt(s))"


class TraceDelay(DelayModel):
    """Latency read from a recorded trace: linear interpolation in ``t``, held at the ends.

    Parameters
    ----------
    t, delay : array_like
        Strictly increasing times (s) and non-negative latencies (s).
    label : str
        Shown by :meth:`describe` (e.g. the file name).
    """

    def __init__(self, t: Sequence[float], delay: Sequence[float], label: str = "trace"):
        self.t = np.asarray(t, dtype=float)
        self.delay = np.asarray(delay, dtype=float)
        if self.t.ndim != 1 or self.t.shape != self.delay.shape or self.t.size == 0:
            raise WncsError("trace delay needs equally long, non-empty 1-D t and delay arrays")
        if np.any(np.diff(self.t) <= 0) or np.any(self.delay < 0) or not np.all(np.isfinite(self.delay)):
            raise WncsError("trace delay needs strictly increasing t and finite delays >= 0")
        self.label = label

    def nominal(self, t: float) -> float:
        return float(np.interp(t, self.t, self.delay))

    def draw(self, t: float) -> float:
        return self.nominal(t)

    def describe(self) -> str:
        return (f"{self.label} ({self.t.size} points over {self.t[-1] - self.t[0]:g} s, "
                f"{_ms(float(self.delay.min()))}..{_ms(float(self.delay.max()))})")


# --------------------------------------------------------------------------- outages


class Outage:
    """Bursts of link outage: Poisson-started, exponentially long.

    Outage starts form a Poisson process of rate ``rate`` (1/s) over the time
    the link is up; each outage lasts an exponential time of mean ``mean_s``
    (s). The long-run fraction of time in outage is
    ``rate * mean_s / (1 + rate * mean_s)``. The schedule is generated lazily
    from ``rng`` and does not depend on the queries, so one object may be
    shared by both directions (a radio outage hits both).

    Parameters
    ----------
    rate : float
        Outage starts per second of up time (>= 0).
    mean_s : float
        Mean outage length (s, > 0).
    mode : {'hold', 'drop'}
        'hold': frames sent during an outage wait until it ends (a reliable
        SPP stream). 'drop': they are lost.
    rng : numpy.random.Generator or int, optional
    blackouts : sequence of (start, end, mode), optional
        Scheduled outages (s, s, 'hold' or 'drop') on top of the random ones;
        they do not change the random schedule. Where a blackout and a random
        outage overlap, a frame leaves at the later of their ends and is lost
        if either drops it.
    """

    def __init__(self, rate: float, mean_s: float, mode: str = "hold", rng=None, blackouts=()):
        self.rate = _check_num("outage rate", rate, lo=0.0)
        self.mean_s = _check_num("outage mean length", mean_s, lo=0.0, lo_open=True)
        if mode not in ("hold", "drop"):
            raise WncsError(f'outage mode must be "hold" or "drop" (got {mode!r})')
        self.mode = mode
        self.rng = _rng(rng)
        self._starts: list[float] = []
        self._ends: list[float] = []
        self._horizon = 0.0  # next outage start not yet generated begins after this
        self.blackouts: list[tuple[float, float, str]] = []
        for a, b, m in blackouts:
            a = _check_num("blackout start", a, lo=0.0)
            b = _check_num("blackout end", b, lo=a, lo_open=True)
            if m not in ("hold", "drop"):
                raise WncsError(f'blackout mode must be "hold" or "drop" (got {m!r})')
            self.blackouts.append((a, b, m))
        self.blackouts.sort()

    def _extend(self, t: float) -> None:
        if self.rate == 0.0:
            return
        while self._horizon <= t:
            a = self._horizon + float(self.rng.exponential(1.0 / self.rate))
            b = a + float(self.rng.exponential(self.mean_s))
            self._starts.append(a)
            self._ends.append(b)
            self._horizon = b

    def interval_at(self, t: float) -> tuple[float, float] | None:
        """The random outage ``(start, end)`` containing ``t`` (start <= t < end), or None (blackouts: :meth:`departure`)."""
        if t < 0.0 or self.rate == 0.0:
            return None
        self._extend(t)
        i = bisect.bisect_right(self._starts, t) - 1
        if i >= 0 and t < self._ends[i]:
            return self._starts[i], self._ends[i]
        return None

    def intervals_until(self, t: float) -> list[tuple[float, float]]:
        """All outages (random and scheduled) that start before ``t``, by start time."""
        self._extend(t)
        out = [(a, b) for a, b in zip(self._starts, self._ends) if a < t]
        out += [(a, b) for a, b, _m in self.blackouts if a < t]
        return sorted(out)

    def departure(self, t: float) -> tuple[float, bool]:
        """(departure time, dropped) of a frame sent at ``t``.

        Outside every outage ``(t, False)``. In a 'drop' outage (random or
        scheduled) the frame is lost: ``(t, True)``. In 'hold' outages it
        leaves when the last of the outages holding it ends (an outage that
        starts before the previous one ends extends the hold).
        """
        t_dep, moved = t, True
        while moved:
            moved = False
            iv = self.interval_at(t_dep)
            if iv is not None:
                if self.mode == "drop":
                    return t, True
                if iv[1] > t_dep:
                    t_dep, moved = iv[1], True
            for a, b, m in self.blackouts:
                if a <= t_dep < b:
                    if m == "drop":
                        return t, True
                    t_dep, moved = b, True
        return t_dep, False

    def describe(self) -> str:
        parts = [f"outages {self.rate:g}/s of mean {self.mean_s:g} s ({self.mode})"] if self.rate else []
        parts += [f"blackout {a:g}..{b:g} s ({m})" for a, b, m in self.blackouts]
        return ", ".join(parts) or "no outages"


# --------------------------------------------------------------------------- channel


@dataclass(slots=True)
class FrameRecord:
    """What happened to one frame.

    Attributes
    ----------
    t_send : float
        When the sender handed the frame to the link (s).
    t_arrival : float
        Arrival of its last byte (s). For a lost frame, when it would have
        arrived (it does not occupy the FIFO).
    sent : bytes
    delivered : bytes or None
        The bytes the receiver gets (bit errors, byte drops applied), or None
        if the frame was lost.
    fate : str
        'delivered', 'lost' (frame loss) or 'outage' (sent during a 'drop'
        outage).
    copies : int
        How many times it was delivered (2 if duplicated; 0 if lost or held
        back by ``reorder`` and never released).
    reordered : bool
        Held back and delivered behind the next frame (its ``t_arrival`` is
        updated when it is released).
    """

    t_send: float
    t_arrival: float
    sent: bytes
    delivered: bytes | None
    fate: str
    copies: int = 1
    reordered: bool = False


@dataclass
class _Stats:
    frames_sent: int = 0
    frames_delivered: int = 0
    frames_lost: int = 0
    frames_outage: int = 0
    bytes_sent: int = 0
    bytes_dropped: int = 0
    bits_flipped: int = 0
    frames_duplicated: int = 0
    frames_reordered: int = 0


class Channel:
    """One direction of the serial link: FIFO, serialisation, delay, loss, errors.

    Parameters
    ----------
    delay : DelayModel or float
        Radio/stack latency (s), without serialisation; a float is a
        :class:`FixedDelay`.
    baud : float
        UART bit rate (bit/s); a byte takes ``bits_per_byte / baud`` s.
    loss : float
        Probability that a whole frame is lost (independent per frame).
    ber : float
        Probability that a bit is flipped (independent per bit, applied per byte).
    byte_drop : float
        Probability that a byte is dropped from the stream (independent per byte).
    dup : float
        Probability that a delivered frame is delivered twice, the copy right
        behind it.
    reorder : float
        Probability that a delivered frame is held back and delivered right
        behind the next frame sent (at most one frame is held at a time).
    outage : Outage, optional
        Outage schedule (may be shared with the other direction).
    rng : numpy.random.Generator or int, optional
        Seeds the loss, bit-error and byte-drop draws (independent streams, so
        enabling one does not change the others).
    bits_per_byte : int
        10 for 8N1.
    name : str
        Used in :meth:`describe` and error messages.

    Notes
    -----
    See the module docstring for the arrival-time formula. Send times must be
    non-decreasing (one sender feeds a stream).
    """

    def __init__(self, delay: DelayModel | float = 0.0, *, baud: float = 115200, loss: float = 0.0,
                 ber: float = 0.0, byte_drop: float = 0.0, dup: float = 0.0, reorder: float = 0.0,
                 outage: Outage | None = None, rng=None, bits_per_byte: int = BITS_PER_BYTE,
                 name: str = "channel"):
        self.name = name
        self.delay = delay if isinstance(delay, DelayModel) else FixedDelay(delay)
        self.baud = _check_num(f"{name} baud", baud, lo=0.0, lo_open=True)
        self.bits_per_byte = int(_check_num(f"{name} bits per byte", bits_per_byte, lo=1))
        self.loss = _check_num(f"{name} frame loss probability", loss, lo=0.0, hi=1.0)
        self.ber = _check_num(f"{name} bit error probability", ber, lo=0.0, hi=1.0)
        self.byte_drop = _check_num(f"{name} byte drop probability", byte_drop, lo=0.0, hi=1.0)
        self.dup = _check_num(f"{name} duplicate probability", dup, lo=0.0, hi=1.0)
        self.reorder = _check_num(f"{name} reorder probability", reorder, lo=0.0, hi=1.0)
        self.outage = outage
        base = _rng(rng)
        self._loss_rng, self._ber_rng, self._drop_rng = _child(base), _child(base), _child(base)
        # drawn after the first three: adding dup/reorder leaves the loss and error streams unchanged
        self._dup_rng, self._reorder_rng = _child(base), _child(base)
        self._held: FrameRecord | None = None  # a frame held back by reorder
        self._queue: deque[tuple[float, bytes]] = deque()
        self._last_arrival = -math.inf
        self._last_send = -math.inf
        self._send_times: list[float] = []
        self.log: list[FrameRecord] = []
        self.stats = _Stats()

    # ---- timing helpers
    def serialisation_time(self, nbytes: int) -> float:
        """Time to clock ``nbytes`` through the UART: ``nbytes * bits_per_byte / baud`` (s)."""
        return nbytes * self.bits_per_byte / self.baud

    def _departure(self, t: float) -> tuple[float, bool]:
        """(departure time, in a 'drop' outage) for a frame sent at ``t``."""
        if self.outage is not None:
            return self.outage.departure(t)
        return t, False

    def _enqueue(self, rec: FrameRecord) -> None:
        """Queue a delivered frame (FIFO from ``rec.t_arrival`` on), and its duplicate."""
        ser = len(rec.sent) * self.bits_per_byte / self.baud
        rec.t_arrival = max(rec.t_arrival, self._last_arrival + ser)
        self._last_arrival = rec.t_arrival
        if rec.delivered:
            self._queue.append((rec.t_arrival, rec.delivered))
        if self.dup > 0.0 and self._dup_rng.random() < self.dup:
            self._last_arrival += ser
            if rec.delivered:
                self._queue.append((self._last_arrival, rec.delivered))
            rec.copies = 2
            self.stats.frames_duplicated += 1

    def _corrupt(self, data: bytes) -> bytes:
        if not data or (self.ber <= 0.0 and self.byte_drop <= 0.0):
            return data
        arr = np.frombuffer(data, dtype=np.uint8).copy()
        if self.ber > 0.0:
            flips = self._ber_rng.random((arr.size, 8)) < self.ber
            n = int(flips.sum())
            if n:
                arr ^= np.packbits(flips, axis=1).ravel()
                self.stats.bits_flipped += n
        if self.byte_drop > 0.0:
            keep = self._drop_rng.random(arr.size) >= self.byte_drop
            self.stats.bytes_dropped += int(arr.size - keep.sum())
            arr = arr[keep]
        return arr.tobytes()

    # ---- API
    def send(self, t: float, data: bytes) -> FrameRecord:
        """Hand ``data`` to the link at time ``t`` (s).

        Returns
        -------
        FrameRecord
            Its fate and arrival time (also appended to :attr:`log`).
        """
        t = float(t)
        if not math.isfinite(t):
            raise WncsError(f"{self.name}: send time must be finite (got {t!r})")
        if t < self._last_send:
            raise WncsError(f"{self.name}: send times must not decrease (got {t!r} after {self._last_send!r}); "
                            "a stream has one sender that advances in time")
        if type(data) is not bytes:
            data = bytes(data)
        self._last_send = t
        ser = len(data) * self.bits_per_byte / self.baud
        t_dep, dropped = (t, False) if self.outage is None else self._departure(t)
        t_arr = max(t_dep + ser + self.delay.draw(t_dep), self._last_arrival + ser)
        self.stats.frames_sent += 1
        self.stats.bytes_sent += len(data)
        lost = self.loss > 0.0 and self._loss_rng.random() < self.loss
        if dropped or lost:
            rec = FrameRecord(t, t_arr, data, None, "outage" if dropped else "lost")
            if dropped:
                self.stats.frames_outage += 1
            else:
                self.stats.frames_lost += 1
        elif self.dup == 0.0 and self.reorder == 0.0:
            out = self._corrupt(data) if (self.ber > 0.0 or self.byte_drop > 0.0) else data
            self._last_arrival = t_arr
            if out:
                self._queue.append((t_arr, out))
            self.stats.frames_delivered += 1
            rec = FrameRecord(t, t_arr, data, out, "delivered")
        else:
            out = self._corrupt(data) if (self.ber > 0.0 or self.byte_drop > 0.0) else data
            self.stats.frames_delivered += 1
            rec = FrameRecord(t, t_arr, data, out, "delivered")
            held, self._held = self._held, None
            if held is None and self.reorder > 0.0 and self._reorder_rng.random() < self.reorder:
                rec.reordered, rec.copies = True, 0
                self._held = rec
                self.stats.frames_reordered += 1
            else:
                self._enqueue(rec)
                if held is not None:
                    held.copies = 1
                    self._enqueue(held)
        self._send_times.append(t)
        self.log.append(rec)
        return rec

    def pop_until(self, t: float) -> list[tuple[float, bytes]]:
        """Remove and return the deliveries with ``t_arrival <= t``, in arrival (= send) order."""
        out = []
        while self._queue and self._queue[0][0] <= t:
            out.append(self._queue.popleft())
        return out

    def next_arrival(self) -> float | None:
        """Arrival time of the next pending delivery, or None if nothing is in flight."""
        return self._queue[0][0] if self._queue else None

    def true_delay_at(self, t: float, nbytes: int | None = None) -> float:
        """The delay (s) a frame sent at ``t`` experiences, last byte included.

        If a frame was sent at ``t`` (within 1 ns) it is that frame's realised
        ``t_arrival - t_send`` (serialisation, jitter, FIFO queueing and outage
        hold included; for a lost frame, the delay it would have had).
        Otherwise it is the delay of a hypothetical frame of ``nbytes`` bytes
        (default: the length of the last frame sent, else 0): outage hold +
        serialisation + the delay model's nominal latency (no jitter, no
        queueing behind earlier frames).
        """
        t = float(t)
        i = bisect.bisect_right(self._send_times, t + _SEND_MATCH_TOL) - 1
        if i >= 0 and abs(self._send_times[i] - t) <= _SEND_MATCH_TOL:
            rec = self.log[i]
            return rec.t_arrival - rec.t_send
        if nbytes is None:
            nbytes = len(self.log[-1].sent) if self.log else 0
        t_dep, _ = self._departure(t)
        return (t_dep - t) + self.serialisation_time(nbytes) + self.delay.nominal(t_dep)

    def describe(self) -> str:
        """One-line description of this direction."""
        parts = [self.delay.describe()]
        if self.loss:
            parts.append(f"frame loss {self.loss:g}")
        if self.ber:
            parts.append(f"bit errors {self.ber:g}/bit")
        if self.byte_drop:
            parts.append(f"byte drops {self.byte_drop:g}/byte")
        if self.dup:
            parts.append(f"duplicates {self.dup:g}")
        if self.reorder:
            parts.append(f"reorders {self.reorder:g}")
        if self.outage is not None:
            parts.append(self.outage.describe())
        return ", ".join(parts)


class Network:
    """Both directions of the link.

    Parameters
    ----------
    uplink : Channel
        Plant -> controller (speed measurements).
    downlink : Channel
        Controller -> plant (control inputs).
    description : str, optional
        Returned by :meth:`describe`; default built from the channels.
    """

    def __init__(self, uplink: Channel, downlink: Channel, description: str | None = None):
        self.uplink = uplink
        self.downlink = downlink
        self._description = description

    def next_arrival(self) -> float | None:
        """The earliest pending delivery in either direction, or None."""
        times = [x for x in (self.uplink.next_arrival(), self.downlink.next_arrival()) if x is not None]
        return min(times) if times else None

    def round_trip_at(self, t: float) -> float:
        """True round-trip delay (s) of a sample sent by the plant at ``t``.

        ``d_up = uplink.true_delay_at(t)``, then the controller answers at once:
        ``d_up + downlink.true_delay_at(t + d_up)``. Frames actually exchanged
        at those instants give their realised delays (see
        :meth:`Channel.true_delay_at`).
        """
        d_up = self.uplink.true_delay_at(t)
        return d_up + self.downlink.true_delay_at(t + d_up)

    def describe(self) -> str:
        """One-line human description."""
        if self._description is not None:
            return self._description
        return f"uplink {self.uplink.describe()}; downlink {self.downlink.describe()}"


# --------------------------------------------------------------------------- traces


def load_trace(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Read a delay trace CSV.

    The file has a header ``t_s,rtt_s`` (the round trip, split equally) or
    ``t_s,uplink_s,downlink_s``, then one row per point; lines starting with
    ``#`` and blank lines are ignored. ``t_s`` must be strictly increasing
    and every delay finite and >= 0.

    Returns
    -------
    t, uplink, downlink : numpy.ndarray
        Times (s) and one-way latencies (s).
    """
    path = Path(path)
    hint = "give a CSV with header t_s,rtt_s or t_s,uplink_s,downlink_s"
    try:
        text = read_text(path, "network trace")
    except WncsError as exc:
        raise WncsError(f"{exc}; {hint}") from None
    rows = [(n, r) for n, r in enumerate(csv.reader(text.splitlines()), start=1)
            if r and "".join(r).strip() and not r[0].lstrip().startswith("#")]
    if not rows:
        raise WncsError(f"network trace {path} is empty; {hint}")
    n0, header = rows[0]
    header = [h.strip() for h in header]
    if header not in (["t_s", "rtt_s"], ["t_s", "uplink_s", "downlink_s"]):
        raise WncsError(f"network trace {path} line {n0}: header is {','.join(header)!r}; {hint}")
    data = []
    for n, r in rows[1:]:
        if len(r) != len(header):
            raise WncsError(f"network trace {path} line {n}: expected {len(header)} columns "
                            f"({','.join(header)}), got {len(r)}")
        vals = []
        for name, cell in zip(header, r):
            try:
                v = float(cell)
            except ValueError:
                raise WncsError(f"network trace {path} line {n}: {name} {cell.strip()!r} is not a number") from None
            if not math.isfinite(v):
                raise WncsError(f"network trace {path} line {n}: {name} must be finite (got {cell.strip()!r})")
            if name != "t_s" and v < 0:
                raise WncsError(f"network trace {path} line {n}: {name} must be >= 0 (got {cell.strip()!r})")
            vals.append(v)
        if data and vals[0] <= data[-1][0]:
            raise WncsError(f"network trace {path} line {n}: t_s must be strictly increasing "
                            f"({vals[0]:g} after {data[-1][0]:g})")
        data.append(vals)
    if not data:
        raise WncsError(f"network trace {path} has a header but no data rows; {hint}")
    a = np.asarray(data, dtype=float)
    if a.shape[1] == 2:
        return a[:, 0], a[:, 1] / 2.0, a[:, 1] / 2.0
    return a[:, 0], a[:, 1], a[:, 2]


# --------------------------------------------------------------------------- presets

#: p2p: round trip (s) and per-direction jitter std (s), thesis 3.10.1.
P2P_RTT = 0.080
P2P_JITTER = 0.002
#: relay: round-trip range (s) of thesis 3.10.1 / fig. 4.7, and walk step std (s/sqrt(s)) per direction.
RELAY_RTT = (0.160, 0.400)
RELAY_STEP_STD = 0.035


def _preset_wired(ss):
    """No delay beyond serialisation, no loss (the thesis's wired loop, chapter 2). Split: 0 / 0."""
    return FixedDelay(0.0), FixedDelay(0.0), "wired (serialisation only)"


def _preset_p2p(ss):
    """Point-to-point HC-05 link (thesis 3.10.1): round trip 80 ms, nearly constant, no loss.

    Split equally: each direction ``N(40 ms, (2 ms)^2)`` per frame, independent
    (the thesis: "80 ms most of the times", "very small fluctuations").
    """
    up_s, down_s = ss.spawn(2)
    half = P2P_RTT / 2.0
    return (NormalDelay(half, P2P_JITTER, _rng(up_s)), NormalDelay(half, P2P_JITTER, _rng(down_s)),
            f"p2p Bluetooth point-to-point, round trip {_ms(P2P_RTT)} ({_ms(half)} each way, "
            f"jitter std {_ms(P2P_JITTER)} each way)")


def _preset_relay(ss):
    """Two intermediate nodes (thesis 3.10.1, 4.8.1, fig. 4.7): round trip wandering in 160-400 ms, no loss.

    Split equally: one reflected random walk in [80, 200] ms (step std 35 ms
    per sqrt(s), so it crosses the range in ``(120/35)^2`` ~ 12 s), shared by
    both directions (the relays carry both), plus independent 2 ms jitter
    per frame and direction, clipped to [80, 200] ms. The round trip therefore
    stays in [160, 400] ms (+ serialisation).
    """
    walk_s, up_s, down_s = ss.spawn(3)
    lo, hi = RELAY_RTT[0] / 2.0, RELAY_RTT[1] / 2.0
    walk = RandomWalkDelay(lo, hi, RELAY_STEP_STD, rng=_rng(walk_s))
    return (JitterDelay(walk, P2P_JITTER, _rng(up_s), lo=lo, hi=hi),
            JitterDelay(walk, P2P_JITTER, _rng(down_s), lo=lo, hi=hi),
            f"relay (two intermediate nodes), round trip {_ms(RELAY_RTT[0])}..{_ms(RELAY_RTT[1])} "
            f"random walk, split equally")


def _preset_fixed(value: str, spec: str):
    """Software-added constant delay (thesis 3.11: 240/300/400 ms): round trip ``S``, split ``S/2`` each way."""
    try:
        s = float(value)
    except ValueError:
        s = math.nan
    if not math.isfinite(s) or s < 0:
        raise WncsError(f'network "{spec}": fixed:S needs a round trip S in seconds >= 0, e.g. fixed:0.3 '
                        f"(got {value!r})")
    return FixedDelay(s / 2.0), FixedDelay(s / 2.0), f"fixed round trip {_ms(s)} ({_ms(s / 2)} each way)"


def _preset_trace(path: str):
    """A recorded trace (see :func:`load_trace`); ``t_s,rtt_s`` is split equally."""
    t, up, down = load_trace(path)
    name = Path(path).name
    return (TraceDelay(t, up, f"trace {name} uplink"), TraceDelay(t, down, f"trace {name} downlink"),
            f"trace {name} ({t.size} points, round trip {_ms(float((up + down).min()))}.."
            f"{_ms(float((up + down).max()))})")


def _valid_list() -> str:
    return ("valid networks: wired, p2p, relay, fixed:S (round trip S in s), or a path to a .csv trace; "
            "modifiers: " + ", ".join("+" + m for m in MODIFIERS))


_PROB_MODS = ("loss", "ber", "bytedrop", "dup", "reorder")


def _parse_blackout(value: str, spec: str) -> tuple[float, float, str, str]:
    """``START:LEN[:hold|drop][:up|down|both]`` -> (start, end, mode, direction)."""
    parts = [x.strip() for x in value.split(":")]
    mode, direction = "hold", LinkDirection.BOTH
    try:
        if not 2 <= len(parts) <= 4:
            raise ValueError
        for extra in parts[2:]:
            if extra in ("hold", "drop"):
                mode = extra
            elif extra in tuple(LinkDirection):
                direction = LinkDirection(extra)
            else:
                raise ValueError
        start, length = float(parts[0]), float(parts[1])
        if not (math.isfinite(start) and start >= 0 and math.isfinite(length) and length > 0):
            raise ValueError
    except ValueError:
        raise WncsError(f'network "{spec}": +blackout needs START:LEN[:hold|drop][:up|down|both] with START >= 0 s '
                        f"and LEN > 0 s, e.g. +blackout=5:2:hold:down (got {value!r})") from None
    return start, start + length, mode, direction


def _parse_modifiers(mods: list[str], spec: str) -> dict:
    out: dict = {"blackout": []}
    for m in mods:
        name, eq, value = m.partition("=")
        name = name.strip()
        value = value.strip()
        if not eq or name not in (*_PROB_MODS, "outage", "blackout"):
            raise WncsError(f'network "{spec}": unknown modifier "+{m}"; valid modifiers: '
                           + ", ".join("+" + v for v in MODIFIERS))
        if name == "blackout":  # may be given several times
            out[name].append(_parse_blackout(value, spec))
            continue
        if name in out:
            raise WncsError(f'network "{spec}": modifier +{name} given twice; give it once')
        if name == "outage":
            parts = value.split(":")
            mode = parts[2].strip() if len(parts) == 3 else "hold"
            try:
                if len(parts) not in (2, 3) or mode not in ("hold", "drop"):
                    raise ValueError
                rate, mean = float(parts[0]), float(parts[1])
                if not (math.isfinite(rate) and rate >= 0 and math.isfinite(mean) and mean > 0):
                    raise ValueError
            except ValueError:
                raise WncsError(f'network "{spec}": +outage needs RATE:MEAN_S[:hold|drop] with RATE >= 0 '
                                f"outages/s and MEAN_S > 0 s, e.g. +outage=0.1:0.5:drop (got {value!r})") from None
            out[name] = (rate, mean, mode)
        else:
            try:
                p = float(value)
            except ValueError:
                p = math.nan
            if not 0.0 <= p <= 1.0:
                raise WncsError(f'network "{spec}": +{name} needs a probability in [0, 1], '
                                f"e.g. +{name}=0.01 (got {value!r})")
            out[name] = p
    return out


def network_from_spec(spec: str, seed=0, baud: float = 115200) -> Network:
    """Build a :class:`Network` from a preset string.

    Syntax: ``BASE[+MOD=VALUE]...``, where BASE is one of

    - ``wired``: serialisation only, no loss;
    - ``p2p``: point-to-point Bluetooth, round trip 80 ms (40 + 40 ms, 2 ms jitter each way);
    - ``relay``: two intermediate nodes, round trip wandering in 160-400 ms (split equally);
    - ``fixed:S``: constant round trip ``S`` s (``S/2`` each way), e.g. ``fixed:0.3``;
    - a path to a CSV trace (``t_s,rtt_s`` split equally, or ``t_s,uplink_s,downlink_s``);

    and the modifiers, each at most once, apply to both directions:

    - ``+loss=P``: each frame lost with probability P (independently per direction);
    - ``+ber=P``: each bit flipped with probability P;
    - ``+bytedrop=P``: each byte dropped with probability P;
    - ``+dup=P``: each delivered frame delivered twice with probability P;
    - ``+reorder=P``: each delivered frame, with probability P, delivered
      behind the next frame of its direction (a swap);
    - ``+outage=RATE:MEAN_S[:hold|drop]``: outages starting at RATE per second of
      up time, exponentially long with mean MEAN_S s, hitting both directions
      at once (one shared schedule); ``hold`` (default) delivers what was sent
      during the outage when it ends, ``drop`` loses it;
    - ``+blackout=START:LEN[:hold|drop][:up|down|both]`` (may be repeated): a
      scheduled outage from START s for LEN s, by default ``hold`` (released
      as a burst at its end) in ``both`` directions.

    Example: ``p2p+loss=0.05+outage=0.1:0.5:drop``. The delays exclude UART
    serialisation (``10 * bytes / baud`` each way), which is added on top.

    Parameters
    ----------
    spec : str
    seed : int or numpy.random.SeedSequence
        Everything random (delays of each direction, loss, errors, outages)
        draws from independent streams spawned from this seed.
    baud : float
        UART bit rate of both directions (bit/s).

    Returns
    -------
    Network
    """
    if not isinstance(spec, str) or not spec.strip():
        raise WncsError(f"empty network spec; {_valid_list()}")
    spec = spec.strip()
    # a trace path may itself hold '+': its base runs to the last ".csv" that ends it or a modifier
    i = spec.lower().rfind(".csv")
    if i >= 0 and (i + 4 == len(spec) or spec[i + 4] == "+"):
        base, rest = spec[: i + 4], spec[i + 4:]
    else:
        base, plus, rest = spec.partition("+")
        rest = plus + rest
    base = base.strip()
    mods = rest.split("+")[1:]
    baud = _check_num("network baud", baud, lo=0.0, lo_open=True)
    if isinstance(seed, np.random.Generator):
        seed = int(seed.integers(0, 2**63 - 1))
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    preset_ss, up_ss, down_ss, outage_ss = ss.spawn(4)
    options = _parse_modifiers(mods, spec)
    if base == NetworkPreset.WIRED:
        up, down, desc = _preset_wired(preset_ss)
    elif base == NetworkPreset.P2P:
        up, down, desc = _preset_p2p(preset_ss)
    elif base == NetworkPreset.RELAY:
        up, down, desc = _preset_relay(preset_ss)
    elif base.startswith("fixed:"):
        up, down, desc = _preset_fixed(base[len("fixed:"):], spec)
    elif base.lower().endswith(".csv") or os.sep in base or "/" in base or Path(base).is_file():
        up, down, desc = _preset_trace(base)
    else:
        raise WncsError(f'unknown network "{base}"; {_valid_list()}')
    rate, mean, mode = options.get("outage", (0.0, 1.0, "hold"))
    blackouts = options["blackout"]

    def outage_for(direction: str) -> Outage:
        # the same seed gives both directions the same random schedule (one radio outage hits both)
        return Outage(rate, mean, mode, _rng(outage_ss),
                      blackouts=[(a, b, m) for a, b, m, d in blackouts if d in (direction, LinkDirection.BOTH)])

    if "outage" not in options and not blackouts:
        out_up = out_down = None
    elif all(d == LinkDirection.BOTH for *_x, d in blackouts):
        out_up = out_down = outage_for(LinkDirection.BOTH)
    else:
        out_up, out_down = outage_for(LinkDirection.UP), outage_for(LinkDirection.DOWN)
    common = dict(baud=baud, loss=options.get("loss", 0.0), ber=options.get("ber", 0.0),
                  byte_drop=options.get("bytedrop", 0.0), dup=options.get("dup", 0.0),
                  reorder=options.get("reorder", 0.0))
    uplink = Channel(up, rng=_rng(up_ss), name="uplink", outage=out_up, **common)
    downlink = Channel(down, rng=_rng(down_ss), name="downlink", outage=out_down, **common)
    extras = [f"{n} {options[n]:g}" for n in _PROB_MODS if n in options]
    if "outage" in options:
        extras.append(f"outages {rate:g}/s of mean {mean:g} s ({mode})")
    extras += [f"blackout {a:g}..{b:g} s ({m}, {d})" for a, b, m, d in blackouts]
    text = "; ".join([desc, *extras, f"{baud:g} baud 8N1"]) if extras else f"{desc}; no loss; {baud:g} baud 8N1"
    return Network(uplink, downlink, text)
