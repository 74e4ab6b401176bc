"""wncs.design.rtt: the delay-estimation rules of thesis 4.2, eq. 4.1/4.2 and Table 4.1."""

from __future__ import annotations

import csv
import random

import numpy as np
import pytest

from conftest import DATA
from wncs.errors import WncsError
from wncs.design.rtt import RttEstimator, estimate_eq42, estimate_trace
from wncs.registry import RTT_RING as RING_SIZE

TABLE41 = DATA / "table41_events.csv"
#: Table 4.1 columns, transcribed.
T1 = [0, 23, 45, 74, 83, 108, 124, 143, 167]          # t_1: send stamps of 50, 60, ..., 130
T2 = [23, 45, 74, 83, 108, 124, 143, 167, 184]        # t_2
T_COL = [23, 22, 29, 9, 25, 16, 19, 24, 17]           # t
TM = [0, 20, 40, 60, 74, 60, 63, 50, 60]              # t_m at samples 0, 20, ..., 160 ms


def _events():
    with open(TABLE41, newline="") as fh:
        return [(float(r["t_ms"]), r["event"], int(r["id"])) for r in csv.DictReader(fh)]


def test_table41_tm_column_reproduced_exactly():
    """Table 4.1 from its own events.

    Provenance of ``tests/data/table41_events.csv``: the byte sent at ``t_1`` (column
    "Sent data") is received when it reappears in the "Received data" column, at that
    row's ``t_2``: 50 sent at 0 comes back at 74, 60@23 -> 83, 70@45 -> 108, 80@74 -> 124,
    90@83 -> 143, 100@108 -> 167, 110@124 -> 184; 120 and 130 are sent at 143 and 167
    and never come back within the table. The controller node is event driven: it sends
    the next byte when a (possibly empty, "0") reply appears, hence the sends at the
    receive instants. Samples every 20 ms; integer ms, so the comparison is exact.
    """
    out = estimate_trace(_events(), 0.02)
    assert [s for s, _ in out[:9]] == [20.0 * k for k in range(9)]
    assert [e for _, e in out[:9]] == TM
    # beyond the table: 100 (108 -> 167) at 180 ms, 110 (124 -> 184) at 200 ms, the
    # first sample at or after the last event
    assert out[9:] == [(180.0, 59.0), (200.0, 60.0)]


def test_thesis_text_rtt_60_at_100ms_is_83_minus_23():
    est = dict(estimate_trace(_events(), 0.02))
    assert est[100.0] == 83 - 23  # "the estimated delay at 100 ms is 60 ms (83 ms - 23 ms)"
    assert est[80.0] == 74 - 0


def test_table_t_column_is_difference_of_consecutive_send_stamps():
    assert list(np.subtract(T2, T1)) == T_COL  # t = t2 - t1 as the table defines it
    # ... but t2 of row i is the send stamp of row i + 1 (except the final receive at 184):
    assert T2[:-1] == T1[1:]
    assert list(np.diff(T1)) == T_COL[:-1]


def test_eq41_eq42_telescope_to_recv_minus_send():
    """Eq. 4.2 t_m = t_2pr - t_1pr + sum t_ipa, and eq. 4.1 t_m = sum t_i, equal t_recv - t_send."""
    sends = {mid: t for t, ev, mid in _events() if ev == "send"}
    order = [mid for t, ev, mid in _events() if ev == "send"]
    for t, ev, mid in _events():
        if ev == "recv":
            i = order.index(mid)
            assert estimate_eq42(T1, i, t) == t - sends[mid]
    # the thesis's worked example at 100 ms: present stamps 74 and 83, past differences 22, 29
    assert estimate_eq42(T1, 1, 83) == (83 - 74) + 22 + 29 == 60
    # eq. 4.1: the sum of the t column entries from the message's row up to the present one
    assert sum(T_COL[1:4]) == 83 - 23


def test_eq42_telescopes_on_random_traces():
    rng = random.Random(7)
    for _ in range(200):
        stamps = np.cumsum([rng.uniform(0, 30) for _ in range(12)])
        i = rng.randrange(12)
        t_recv = stamps[i] + rng.uniform(1e-3, 150)
        # sums of differences: rounding only, far below 1e-9 ms
        assert estimate_eq42(stamps, i, t_recv) == pytest.approx(t_recv - stamps[i], abs=1e-9)


def test_eq42_bad_inputs():
    with pytest.raises(WncsError, match="cannot come back"):
        estimate_eq42([0, 10], 1, 5)
    with pytest.raises(WncsError, match="outside"):
        estimate_eq42([0, 10], 2, 50)


# --------------------------------------------------------------------------- the rules
def test_first_sample_does_not_grow_then_vacant_sampling_adds_ts():
    e = RttEstimator(0.02)
    assert e.sample(0.0) == 0.0
    assert e.sample(0.02) == pytest.approx(0.02, abs=1e-15)
    assert e.sample(0.04) == pytest.approx(0.04, abs=1e-15)


def test_normal_transmission():
    e = RttEstimator(0.02)
    e.sample(0.0)
    e.on_send(1, 0.0)
    assert e.on_recv(1, 0.012)
    assert e.sample(0.02) == pytest.approx(0.012, abs=1e-15)


def test_message_rejection_latest_arrival_counts():
    e = RttEstimator(0.02)
    e.sample(0.0)
    e.on_send(2, 0.0)
    e.on_send(3, 0.010)
    e.on_recv(2, 0.025)  # RTT 25 ms
    e.on_recv(3, 0.031)  # RTT 21 ms, arrived later: this one counts
    assert e.sample(0.04) == pytest.approx(0.021, abs=1e-15)
    e.on_send(4, 0.04)
    e.on_send(5, 0.041)
    e.on_recv(5, 0.050)  # out of order: 5 arrives first ...
    e.on_recv(4, 0.055)  # ... 4 arrives last and counts
    assert e.sample(0.06) == pytest.approx(0.015, abs=1e-15)


def test_delayed_transmission_follows_each_measurement():
    e = RttEstimator(0.02)
    e.sample(0.0)
    got = []
    for k, rtt in enumerate((0.071, 0.064, 0.080), 1):
        e.on_send(k, k * 0.02)
        e.on_recv(k, k * 0.02 + rtt)
        got.append(e.sample(0.2 + k * 0.02))
    np.testing.assert_allclose(got, [0.071, 0.064, 0.080], atol=1e-15)


def test_unknown_duplicate_and_stale_ids_are_ignored():
    e = RttEstimator(0.02)
    e.sample(0.0)
    assert not e.on_recv(99, 0.01)  # never sent
    assert e.sample(0.02) == pytest.approx(0.02)  # so the sample was vacant
    e.on_send(1, 0.02)
    assert e.on_recv(1, 0.03)
    assert not e.on_recv(1, 0.035)  # already received
    for k in range(100, 100 + RING_SIZE + 1):  # push id 100 out of the ring
        e.on_send(k, 0.04)
    assert not e.on_recv(100, 0.05)
    assert e.on_recv(101, 0.05)


def test_hold_is_subtracted_and_estimate_is_bounded():
    e = RttEstimator(0.02, max_estimate=0.05)
    e.sample(0.0)
    e.on_send(1, 0.0)
    e.on_recv(1, 0.030, hold=0.004)
    assert e.sample(0.04) == pytest.approx(0.026, abs=1e-15)
    for k in range(3, 8):
        last = e.sample(k * 0.02)
    assert last == 0.05
    assert RttEstimator(0.02).max_estimate == pytest.approx(RING_SIZE * 0.02)


def test_hold_longer_than_the_round_trip_is_ignored_and_keeps_the_id():
    """As wncs_rtt_on_recv: no negative measurement, the id stays outstanding for a later reply."""
    e = RttEstimator(0.02)
    e.sample(0.0)
    e.on_send(7, 0.0)
    assert not e.on_recv(7, 0.010, hold=0.015)
    assert e.on_recv(7, 0.030, hold=0.005)
    assert e.sample(0.04) == pytest.approx(0.025, abs=1e-15)


def test_recv_at_a_sample_instant_counts_for_that_sample():
    ev = [(0, "send", 1), (40, "recv", 1), (40, "send", 2), (40.5, "recv", 2)]
    out = dict(estimate_trace(ev, 0.02))
    assert out[40.0] == 40.0  # interval (20, 40] includes 40
    assert out[60.0] == 0.5  # 40.5 belongs to (40, 60]


def test_bad_inputs():
    with pytest.raises(WncsError, match="ts must be > 0"):
        RttEstimator(0.0)
    with pytest.raises(WncsError, match="time goes backwards"):
        estimate_trace([(10, "send", 1), (5, "recv", 1)], 0.02)
    with pytest.raises(WncsError, match="unknown event 'ack'"):
        estimate_trace([(10, "ack", 1)], 0.02)
    with pytest.raises(WncsError, match="sample times must not decrease"):
        e = RttEstimator(0.02)
        e.sample(0.02)
        e.sample(0.02)  # the same instant twice is allowed (two frames in one millisecond)
        e.sample(0.01)


def test_unknown_recv_warns_once():
    msgs = []
    out = estimate_trace(_events() + [(190.0, "recv", 7), (195.0, "recv", 8)], 0.02, warn=msgs.append)
    assert len(msgs) == 1 and "ignored 2 recv" in msgs[0] and "7, 8" in msgs[0]
    assert out == estimate_trace(_events(), 0.02)
