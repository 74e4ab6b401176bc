"""Round-trip-time measurement and delay estimation (thesis 4.2-4.3, eq. 4.1-4.2, Table 4.1).

The controller node stamps every message it sends and, when the plant node
echoes it back, measures the round trip ``t_recv - t_send - hold``. At each
sampling instant the estimate ``t_m`` follows the four rules of section 4.2
(normal transmission, vacant sampling, message rejection, delayed
transmission), exactly as fixed in ``docs/formats.md`` ("The RTT estimator");
the C runtime's ``wncs_rtt_*`` implements the same state machine.

Eq. 4.2 (``t_m = t_2pr - t_1pr + sum t_ipa``) is provided as
:func:`estimate_eq42` to show that it telescopes to ``t_recv - t_send``:
the thesis sums differences of consecutive send stamps only because its
firmware overwrote each send time; this module stores the send time of each
outstanding id instead.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Callable, Iterable, Sequence

import numpy as np

from wncs.errors import WncsError
from wncs.registry import RTT_RING

__all__ = ["RttEstimator", "estimate_eq42", "estimate_trace", "EVENTS", "MAX_TRACE_SAMPLES"]
#: Event names of a trace.
EVENTS = ("send", "recv")
#: Longest trace :func:`estimate_trace` replays, in samples (one output row each): 10^7 samples are
#: 55 h at 20 ms and ~15 s of replay (1.3 s CPU per 10^6 measured); a trace beyond it (e.g. an event at t = 1e12 ms, which
#: would be 5e10 rows) is refused with one line instead of running for days.
MAX_TRACE_SAMPLES = 10_000_000


def _finite(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise WncsError(f"{name} must be a number (got {value!r})") from None
    if not math.isfinite(v):
        raise WncsError(f"{name} must be finite (got {value!r})")
    return v


class RttEstimator:
    """Online delay estimate ``t_m`` of section 4.2 (rules) and eq. 4.2.

    Times may be in any one unit (the Python API uses s; :func:`estimate_trace`
    runs it in ms), as long as ``ts``, stamps and ``max_estimate`` agree.

    Parameters
    ----------
    ts : float
        Sampling period, > 0.
    max_estimate : float, optional
        Upper bound of the estimate (vacant sampling would otherwise grow it
        without bound during a link outage). Default ``RTT_RING * ts``: the
        estimator remembers only the last ``RTT_RING`` (:mod:`wncs.registry`, 32) send
        stamps, i.e. that many samples of history at one message per sample.
    initial : float
        Estimate before the first measurement (0 in the thesis, Table 4.1).

    Notes
    -----
    Rules (docs/formats.md), applied by :meth:`sample`:

    * normal / delayed transmission: a measurement arrived since the previous
      sample -> the estimate is that measurement;
    * message rejection: several arrived -> only the latest arrival counts;
    * vacant sampling: none arrived -> the estimate grows by ``ts``;
    * the first sample returns the initial estimate without growing it.

    Measurements are clamped to ``max_estimate``; a reply whose ``hold`` is
    longer than its round trip is ignored and its id stays outstanding
    (the behaviour of ``wncs_rtt_on_recv``).
    """

    def __init__(self, ts: float, max_estimate: float | None = None, initial: float = 0.0):
        self.ts = _finite(ts, "ts")
        if self.ts <= 0:
            raise WncsError(f"ts must be > 0 (got {ts!r}); give the sampling period")
        self.max_estimate = RTT_RING * self.ts if max_estimate is None else _finite(max_estimate, "max_estimate")
        if self.max_estimate < 0:
            raise WncsError(f"max_estimate must be >= 0 (got {max_estimate!r})")
        initial = _finite(initial, "initial")
        self.estimate = min(max(initial, 0.0), self.max_estimate)
        self._ring: deque[tuple[object, float]] = deque(maxlen=RTT_RING)
        self._latest: tuple[float, float] | None = None  # (arrival time, measurement) in this sample
        self._first = True
        self._last_sample: float | None = None

    def on_send(self, id, t: float) -> None:
        """Message ``id`` left at ``t`` (a re-used id replaces its older stamp)."""
        t = _finite(t, "send time")
        for i, (rid, _) in enumerate(self._ring):
            if rid == id:
                del self._ring[i]
                break
        self._ring.append((id, t))

    def on_recv(self, id, t: float, hold: float = 0.0) -> bool:
        """Message ``id`` came back at ``t`` after the peer held it ``hold``.

        Returns
        -------
        bool
            True if it gave a measurement ``t - t_send(id) - hold``; False if
            ``id`` is unknown or stale (never sent, pushed out of the ring of
            the last :data:`RTT_RING` ids, or already received) or the
            measurement would be negative -- it is then ignored.
        """
        t = _finite(t, "receive time")
        hold = _finite(hold, "hold")
        for i in range(len(self._ring) - 1, -1, -1):
            rid, t_send = self._ring[i]
            if rid == id:
                if t - t_send - hold < 0.0:
                    return False  # a hold longer than the round trip is no measurement (as wncs_rtt.c)
                del self._ring[i]
                m = min(t - t_send - hold, self.max_estimate)
                if self._latest is None or t >= self._latest[0]:
                    self._latest = (t, m)
                return True
        return False

    def sample(self, t: float) -> float:
        """Apply the rules at the sampling instant ``t``; return the estimate."""
        t = _finite(t, "sample time")
        if self._last_sample is not None and t < self._last_sample:
            raise WncsError(f"sample times must not decrease (got {t} after {self._last_sample})")
        self._last_sample = t
        if self._latest is not None:
            self.estimate = self._latest[1]
        elif not self._first:
            self.estimate = min(self.estimate + self.ts, self.max_estimate)
        self._latest = None
        self._first = False
        return self.estimate


def estimate_eq42(send_stamps: Sequence[float], sent_index: int, t_recv: float) -> float:
    """Eq. 4.2: ``t_m = t_2pr - t_1pr + sum_i t_ipa``.

    Parameters
    ----------
    send_stamps : sequence of float
        All send stamps ``t_1`` in order (the ``t_1`` column of Table 4.1).
    sent_index : int
        Index in ``send_stamps`` of the message that came back.
    t_recv : float
        Its receive stamp, the present stamp ``t_2pr``.

    Returns
    -------
    float
        ``t_2pr - t_1pr`` (``t_1pr`` = the latest send stamp before
        ``t_recv``) plus the differences ``t_ipa`` of consecutive past send
        stamps from the message's own stamp up to ``t_1pr``. This telescopes
        to ``t_recv - send_stamps[sent_index]``.
    """
    stamps = np.asarray(send_stamps, dtype=float)
    if stamps.ndim != 1 or not len(stamps) or np.any(np.diff(stamps) < 0):
        raise WncsError("send_stamps must be a non-empty, non-decreasing list of times")
    if not 0 <= sent_index < len(stamps):
        raise WncsError(f"sent_index {sent_index} is outside the {len(stamps)} send stamps")
    j = int(np.searchsorted(stamps, t_recv, side="left")) - 1  # latest send strictly before t_recv
    if j < sent_index:
        raise WncsError(f"message {sent_index} (sent at {stamps[sent_index]}) cannot come back at {t_recv}")
    t_ipa = np.diff(stamps)[sent_index:j]
    return float(t_recv - stamps[j] + t_ipa.sum())


def estimate_trace(
    events: Iterable[Sequence],
    ts: float,
    max_estimate: float | None = None,
    warn: Callable[[str], None] | None = None,
) -> list[tuple[float, float]]:
    """Run :class:`RttEstimator` over a recorded trace (Table 4.1).

    Parameters
    ----------
    events : iterable of (t_ms, event, id) or (t_ms, event, id, hold_ms)
        In time order; ``event`` is ``'send'`` or ``'recv'``; times in ms, >= 0.
    ts : float
        Sampling period (s).
    max_estimate : float, optional
        Bound of the estimate (s); default ``RTT_RING * ts``.
    warn : callable, optional
        Called once with a one-line summary if receives of unknown or stale
        ids were ignored (docs/formats.md: they are ignored, not errors).

    Returns
    -------
    list of (sample_ms, estimate_ms)
        Samples at 0, ts, 2 ts, ... up to the first sample at or after the
        last event (so every event is counted). A receive at
        ``T - ts < t <= T`` counts for the sample at ``T``.

    Raises
    ------
    WncsError
        A malformed event, or a trace longer than :data:`MAX_TRACE_SAMPLES` samples.
    """
    ts = _finite(ts, "ts")
    if ts <= 0:
        raise WncsError(f"ts must be > 0 s (got {ts!r})")
    ts_ms = ts * 1000.0
    est = RttEstimator(ts_ms, None if max_estimate is None else _finite(max_estimate, "max_estimate") * 1000.0)
    rows = []
    last_t = 0.0
    for n, ev in enumerate(events, 1):
        if len(ev) not in (3, 4):
            raise WncsError(f"event {n}: expected (t_ms, event, id[, hold_ms]), got {tuple(ev)!r}")
        t = _finite(ev[0], f"event {n} t_ms")
        kind = ev[1]
        if kind not in EVENTS:
            raise WncsError(f"event {n}: unknown event {kind!r}; use 'send' or 'recv'")
        if t < 0:
            raise WncsError(f"event {n}: t_ms must be >= 0 (got {t})")
        if t < last_t:
            raise WncsError(f"event {n}: time goes backwards ({t} ms after {last_t} ms); sort the events by time")
        last_t = t
        hold = _finite(ev[3], f"event {n} hold_ms") if len(ev) == 4 and ev[3] is not None else 0.0
        rows.append((t, kind, ev[2], hold))

    def sample_of(t):  # index k of the sample T_k = k ts with T_k - ts < t <= T_k
        k = math.ceil(t / ts_ms)
        if k > 0 and abs(t - (k - 1) * ts_ms) <= 1e-9 * max(1.0, t):
            k -= 1  # t is a sample instant up to rounding
        return k

    n_samples = sample_of(last_t) + 1 if rows else 1
    if n_samples > MAX_TRACE_SAMPLES:
        raise WncsError(f"the trace spans {n_samples:.3g} samples of {ts_ms:g} ms (last event at t_ms = {last_t:.6g}); "
                        f"at most {MAX_TRACE_SAMPLES:.0e} samples ({MAX_TRACE_SAMPLES * ts / 3600:.3g} h) are replayed: "
                        "check that t_ms is in milliseconds, or cut the trace")
    out: list[tuple[float, float]] = []
    ignored: list[tuple[int, object]] = []
    i = 0
    for k in range(n_samples):
        while i < len(rows) and sample_of(rows[i][0]) <= k:
            t, kind, mid, hold = rows[i]
            if kind == "send":
                est.on_send(mid, t)
            elif not est.on_recv(mid, t, hold):
                ignored.append((i + 1, mid))
            i += 1
        out.append((k * ts_ms, est.sample(k * ts_ms)))
    if ignored and warn is not None:
        ids = ", ".join(str(m) for _, m in ignored[:5]) + (", ..." if len(ignored) > 5 else "")
        warn(f"ignored {len(ignored)} recv event(s) of ids never sent or already received (ids {ids}; first at event {ignored[0][0]})")
    return out
