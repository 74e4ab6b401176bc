"""wncs.sim.network: FIFO timing, presets against thesis 3.10.1, loss/error/outage statistics, specs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import DATA
from wncs.errors import WncsError
from wncs.sim.network import (
    Channel,
    FixedDelay,
    Network,
    Outage,
    RandomWalkDelay,
    UniformDelay,
    load_trace,
    network_from_spec,
)

DATA = DATA
TS = 0.02  # s, the thesis sampling period
SER8 = 8 * 10 / 115200  # s, one 8-byte frame at 115200 baud 8N1


def exchange(net: Network, duration: float, nbytes: int = 8):
    """The thesis loop: the plant sends every Ts, the controller answers on arrival.

    Returns the send times and the RTT measured from the frames' own time stamps.
    """
    ts, rtt = [], []
    for k in range(int(round(duration / TS))):
        t = k * TS
        up = net.uplink.send(t, bytes(nbytes))
        if up.delivered is None:
            continue
        down = net.downlink.send(up.t_arrival, bytes(nbytes))
        ts.append(t)
        rtt.append(down.t_arrival - t)
    return np.array(ts), np.array(rtt)


# --------------------------------------------------------------------------- timing


def test_serialisation_time_8n1():
    ch = Channel(0.0, baud=115200)
    # 8 bytes * 10 bits (start + 8 data + stop) / 115200 bit/s = 694.44 us
    assert ch.serialisation_time(8) == pytest.approx(694.444e-6, abs=0.001e-6)
    net = network_from_spec("wired")
    net.uplink.send(1.0, b"\x01" * 8)
    assert net.uplink.next_arrival() == 1.0 + SER8
    assert net.uplink.pop_until(1.0 + SER8 * 0.999) == []
    assert net.uplink.pop_until(2.0) == [(1.0 + SER8, b"\x01" * 8)]
    assert net.uplink.next_arrival() is None and net.downlink.next_arrival() is None


def test_back_to_back_frames_are_spaced_by_serialisation():
    ch = Channel(FixedDelay(0.01), baud=9600)
    for _ in range(3):
        ch.send(0.0, b"abcd")
    ser = 4 * 10 / 9600
    got = ch.pop_until(1.0)
    assert [t for t, _ in got] == pytest.approx([0.01 + ser, 0.01 + 2 * ser, 0.01 + 3 * ser], abs=1e-15)


def test_fifo_preserved_under_random_delays():
    n = 2000
    ch = Channel(UniformDelay(0.0, 0.1, rng=1), baud=115200)
    send_t = np.arange(n) * 1e-3
    for k, t in enumerate(send_t):
        ch.send(t, k.to_bytes(2, "big"))
    got = ch.pop_until(math.inf)
    assert [int.from_bytes(b, "big") for _, b in got] == list(range(n))
    arr = np.array([t for t, _ in got])
    ser = 2 * 10 / 115200
    # the recursion arrival_k = max(t_k + ser + d_k, arrival_{k-1} + ser), d_k replayed from the same seed
    d = np.random.default_rng(1).uniform(0.0, 0.1, n)
    expect = np.empty(n)
    prev = -math.inf
    for k in range(n):
        prev = expect[k] = max(send_t[k] + ser + d[k], prev + ser)
    np.testing.assert_allclose(arr, expect, rtol=0, atol=1e-12)
    # the test means something: without FIFO most frames would overtake each other
    free = send_t + ser + d
    assert np.sum(np.diff(free) < 0) > n / 4
    assert np.all(np.diff(arr) >= ser - 1e-12)


def test_send_times_must_not_decrease():
    ch = Channel(0.0, name="uplink")
    ch.send(1.0, b"x")
    with pytest.raises(WncsError, match="uplink: send times must not decrease"):
        ch.send(0.5, b"x")


# --------------------------------------------------------------------------- presets


def test_p2p_round_trip_is_80_ms():
    net = network_from_spec("p2p", seed=3)
    ts, rtt = exchange(net, 20.0)  # 1000 round trips
    assert len(rtt) == 1000  # no loss (thesis 3.10.1)
    expected = 0.080 + 2 * SER8
    sd = math.sqrt(2) * 0.002  # two independent N(., 2 ms) directions
    # mean of 1000: standard error sd / sqrt(1000) = 0.089 ms; 5 standard errors
    assert abs(rtt.mean() - expected) < 5 * sd / math.sqrt(1000)
    # sample std of 1000 normals has relative standard error 1/sqrt(2*999) = 2.2 %; 5 of them: 11 %
    assert rtt.std(ddof=1) == pytest.approx(sd, rel=0.11)
    # "nearly constant": the largest of 1000 normal deviations is ~3.3 sd; 6 sd cannot be reached by chance
    assert np.max(np.abs(rtt - expected)) < 6 * sd
    # the true round trip of the frames actually exchanged is the one they measure
    np.testing.assert_allclose([net.round_trip_at(t) for t in ts], rtt, rtol=0, atol=1e-12)


def test_relay_round_trip_stays_in_range_and_wanders():
    net = network_from_spec("relay", seed=0)
    ts, rtt = exchange(net, 60.0)
    assert len(rtt) == 3000
    lo, hi = 0.160 + 2 * SER8, 0.400 + 2 * SER8  # each direction clipped to [80, 200] ms, + serialisation
    assert rtt.min() >= lo - 1e-12 and rtt.max() <= hi + 1e-12
    # the reflected walk crosses its 120 ms range in about (120/35)^2 = 12 s, so 60 s hold ~5 crossing
    # times; over seeds 0..199 the 60 s coverage was >= 87 % (median 99 %). Require 80 %.
    assert (rtt.max() - rtt.min()) / 0.240 > 0.80
    # and it moves slowly: 20 ms apart the round trip changes by ~10 ms (walk) + jitter, never by 100 ms
    assert np.max(np.abs(np.diff(rtt))) < 0.100
    assert np.std(np.diff(rtt)) < 0.02


def test_fixed_round_trip_is_exact():
    net = network_from_spec("fixed:0.3")
    _, rtt = exchange(net, 1.0)
    np.testing.assert_allclose(rtt, 0.3 + 2 * SER8, rtol=0, atol=1e-12)
    fresh = network_from_spec("fixed:0.3")
    assert fresh.round_trip_at(5.0) == pytest.approx(0.3, abs=1e-15)  # no frame yet: zero-length
    assert fresh.uplink.true_delay_at(5.0, nbytes=8) == pytest.approx(0.15 + SER8, abs=1e-15)


def test_wired_has_serialisation_only():
    _, rtt = exchange(network_from_spec("wired"), 1.0, nbytes=6)
    np.testing.assert_allclose(rtt, 2 * 6 * 10 / 115200, rtol=0, atol=1e-12)
    _, rtt = exchange(network_from_spec("wired", baud=9600), 1.0, nbytes=6)
    np.testing.assert_allclose(rtt, 2 * 6 * 10 / 9600, rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- loss, errors, outages


def test_frame_loss_rate_is_binomial():
    n, p = 5000, 0.1
    net = network_from_spec("p2p+loss=0.1", seed=5)
    for k in range(n):
        net.uplink.send(k * TS, b"12345678")
    lost = net.uplink.stats.frames_lost
    # Binomial(5000, 0.1): mean 500, sd 21.2; 5 sd
    assert abs(lost - n * p) < 5 * math.sqrt(n * p * (1 - p))
    assert len(net.uplink.pop_until(math.inf)) == n - lost
    assert [r.fate for r in net.uplink.log].count("lost") == lost


def test_bit_errors_flip_bits_at_the_given_rate():
    rng = np.random.default_rng(11)
    net = network_from_spec("wired+ber=1e-3", seed=2)
    frames = [rng.integers(0, 256, 100, dtype=np.uint8).tobytes() for _ in range(1000)]
    for k, f in enumerate(frames):
        net.uplink.send(k * TS, f)
    got = net.uplink.pop_until(math.inf)
    assert len(got) == 1000 and all(len(b) == 100 for _, b in got)  # corrupted, not shortened or lost
    sent = np.frombuffer(b"".join(frames), np.uint8)
    recv = np.frombuffer(b"".join(b for _, b in got), np.uint8)
    flips = np.unpackbits(sent ^ recv).reshape(-1, 8).astype(np.int64)
    assert flips.sum() == net.uplink.stats.bits_flipped
    nbits = sent.size * 8  # 800000 bits, Binomial mean 800, sd 28.3; 5 sd
    assert abs(flips.sum() - nbits * 1e-3) < 5 * math.sqrt(nbits * 1e-3)
    # every bit position is hit (each ~Binomial(100000, 1e-3): mean 100, sd 10; 5 sd)
    assert np.all(np.abs(flips.sum(axis=0) - 100) < 50)


def test_byte_drops_shorten_frames_keeping_order():
    net = network_from_spec("wired+bytedrop=0.05", seed=4)
    frames = [bytes(range(k % 200, k % 200 + 50)) for k in range(400)]  # 20000 bytes
    for k, f in enumerate(frames):
        net.uplink.send(k * TS, f)
    recs = net.uplink.log
    dropped = sum(len(r.sent) - len(r.delivered) for r in recs)
    assert dropped == net.uplink.stats.bytes_dropped
    # Binomial(20000, 0.05): mean 1000, sd 30.8; 5 sd
    assert abs(dropped - 1000) < 5 * math.sqrt(20000 * 0.05 * 0.95)
    for r in recs:  # what arrives is an in-order subsequence of what was sent
        it = iter(r.sent)
        assert all(b in it for b in r.delivered)


def test_outage_schedule_statistics():
    rate, mean = 0.5, 1.0
    out = Outage(rate, mean, "drop", rng=9)
    horizon = 2000.0
    iv = np.array(out.intervals_until(horizon))
    lengths = iv[:, 1] - iv[:, 0]
    # ~667 exponential lengths of mean 1 s: standard error 1/sqrt(667) = 0.039 s; 5 of them
    assert abs(lengths.mean() - mean) < 5 * mean / math.sqrt(len(lengths))
    down = np.sum(np.minimum(iv[:, 1], horizon) - iv[:, 0]) / horizon
    # two-state Markov (a = rate, b = 1/mean): fraction a/(a+b) = 1/3, var of the time spent down
    # over T is 2ab/(a+b)^3 * T, so sd of the fraction = sqrt(0.296 * 2000) / 2000 = 0.012; 5 sd
    a, b = rate, 1.0 / mean
    sd = math.sqrt(2 * a * b / (a + b) ** 3 * horizon) / horizon
    assert abs(down - a / (a + b)) < 5 * sd


def test_outage_drop_loses_exactly_what_is_sent_during_it():
    net = network_from_spec("p2p+outage=0.5:1:drop", seed=6)
    assert net.uplink.outage is net.downlink.outage  # one radio outage hits both directions
    for k in range(10000):  # 200 s
        net.uplink.send(k * TS, b"abcdefgh")
    iv = net.uplink.outage.intervals_until(200.0)
    assert len(iv) > 30  # ~67 expected: the test exercises many outages
    for r in net.uplink.log:
        inside = any(a <= r.t_send < b for a, b in iv)
        assert (r.fate == "outage") == inside
    frac = net.uplink.stats.frames_outage / 10000
    assert 0.15 < frac < 0.5  # 1/3 expected, sd ~0.04 over 200 s (see the schedule test)


def test_outage_hold_delays_then_delivers_in_a_burst():
    spec = "wired+outage=0.5:1:{}"
    hold = network_from_spec(spec.format("hold"), seed=6)
    drop = network_from_spec(spec.format("drop"), seed=6)
    for k in range(5000):  # 100 s
        hold.uplink.send(k * TS, k.to_bytes(8, "big"))
        drop.uplink.send(k * TS, k.to_bytes(8, "big"))
    iv = hold.uplink.outage.intervals_until(100.0)
    assert iv == drop.uplink.outage.intervals_until(100.0)  # the mode does not change the schedule
    got = hold.uplink.pop_until(math.inf)
    assert [int.from_bytes(b, "big") for _, b in got] == list(range(5000))  # nothing lost, in order
    arrival = {int.from_bytes(b, "big"): t for t, b in got}
    n_held = 0
    for a, b in iv:
        held = [k for k in range(5000) if a <= k * TS < b]
        # everything sent during [a, b) leaves at b and arrives back to back, one frame time apart
        for j, k in enumerate(held, start=1):
            assert arrival[k] == pytest.approx(b + j * SER8, abs=1e-12)
            assert hold.uplink.true_delay_at(k * TS) == pytest.approx(b + j * SER8 - k * TS, abs=1e-12)
        n_held += len(held)
    assert n_held == drop.uplink.stats.frames_outage > 100


def _numbered(ch: Channel, n: int, t0: float = 0.0) -> None:
    for k in range(n):
        ch.send(t0 + k * TS, k.to_bytes(8, "big"))


def test_dup_delivers_a_second_copy_right_behind_the_first():
    ch = Channel(0.01, dup=0.3, rng=3)
    _numbered(ch, 5000)
    got = ch.pop_until(math.inf)
    seq = [int.from_bytes(b, "big") for _, b in got]
    dups = [r for r in ch.log if r.copies == 2]
    # binomial(5000, 0.3): sd 32; 5 sd
    assert abs(len(dups) - 1500) < 5 * math.sqrt(5000 * 0.3 * 0.7)
    assert ch.stats.frames_duplicated == len(dups)
    assert len(seq) == 5000 + len(dups)
    assert sorted(set(seq)) == list(range(5000))  # nothing lost, in order, each twice at most
    assert seq == sorted(seq)
    times = dict()
    for t, b in got:
        times.setdefault(int.from_bytes(b, "big"), []).append(t)
    for r in dups:
        k = int.from_bytes(r.sent, "big")
        a, b = times[k]
        assert a == pytest.approx(k * TS + SER8 + 0.01, abs=1e-12) and b == pytest.approx(a + SER8, abs=1e-12)


def test_reorder_swaps_a_frame_with_the_next_one():
    ch = Channel(0.01, reorder=0.2, rng=4)
    _numbered(ch, 5000)
    got = [int.from_bytes(b, "big") for _, b in ch.pop_until(math.inf)]
    held = [r for r in ch.log if r.reordered]
    assert abs(len(held) - 5000 * 0.2 / 1.2) < 5 * math.sqrt(5000 * 0.2)  # a frame is not held while one is
    assert ch.stats.frames_reordered == len(held)
    # every held frame k (except one held at the very end) arrives right behind k + 1
    pos = {k: i for i, k in enumerate(got)}
    for r in held:
        k = int.from_bytes(r.sent, "big")
        if k == 4999:
            assert k not in pos and r.copies == 0
            continue
        assert pos[k] == pos[k + 1] + 1
        assert ch.true_delay_at(k * TS) == pytest.approx(TS + 0.01 + 2 * SER8, abs=1e-12)
    inversions = sum(1 for a, b in zip(got, got[1:]) if b < a)
    assert inversions == len([r for r in held if r.copies == 1])
    assert sorted(got) == [k for k in range(5000) if k in pos]


def test_dup_and_reorder_do_not_change_loss_and_delays():
    plain = network_from_spec("relay+loss=0.1+ber=1e-3", seed=8)
    faulty = network_from_spec("relay+loss=0.1+ber=1e-3+dup=0.1+reorder=0.1", seed=8)
    for net in (plain, faulty):
        for k in range(500):
            net.uplink.send(k * TS, b"12345678")
    assert [r.fate for r in plain.uplink.log] == [r.fate for r in faulty.uplink.log]
    assert [r.delivered for r in plain.uplink.log] == [r.delivered for r in faulty.uplink.log]
    assert faulty.uplink.stats.frames_duplicated > 20 and faulty.uplink.stats.frames_reordered > 20


def test_blackout_holds_one_direction_then_releases_a_burst():
    net = network_from_spec("fixed:0.08+blackout=1:0.5:hold:down", seed=1)
    assert net.uplink.outage is not net.downlink.outage
    _numbered(net.uplink, 100)
    _numbered(net.downlink, 100, t0=0.04)
    up = net.uplink.pop_until(math.inf)
    assert all(t == pytest.approx(k * TS + 0.04 + SER8, abs=1e-12) for k, (t, _b) in enumerate(up))  # untouched
    down = net.downlink.pop_until(math.inf)
    assert [int.from_bytes(b, "big") for _, b in down] == list(range(100))
    held = [k for k in range(100) if 1.0 <= 0.04 + k * TS < 1.5]
    assert len(held) == 25
    for j, k in enumerate(held, start=1):  # leave at 1.5 s, 40 ms latency, then back to back
        assert down[k][0] == pytest.approx(1.5 + 0.04 + j * SER8, abs=1e-12)
    after = held[-1] + 1  # the first frame sent after the blackout queues behind the burst
    assert down[after][0] == pytest.approx(max(0.04 + after * TS + 0.04 + SER8, down[held[-1]][0] + SER8), abs=1e-12)


def test_blackout_drop_and_overlap_with_random_outages():
    net = network_from_spec("wired+blackout=2:1:drop+outage=0.5:1:hold", seed=6)
    assert net.uplink.outage is net.downlink.outage
    _numbered(net.uplink, 500)
    rnd = [(a, b) for a, b in zip(net.uplink.outage._starts, net.uplink.outage._ends)]
    for r in net.uplink.log:
        in_black = 2.0 <= r.t_send < 3.0
        in_rnd = any(a <= r.t_send < b for a, b in rnd)
        if in_black:
            assert r.fate == "outage"
        elif not in_rnd:
            assert r.fate == "delivered" and r.t_arrival >= r.t_send + SER8 - 1e-12
        else:  # held by a random outage: leaves at its end, unless that end falls in the blackout
            end = next(b for a, b in rnd if a <= r.t_send < b)
            assert r.fate == ("outage" if 2.0 <= end < 3.0 else "delivered")
    assert (2.0, 3.0) in net.uplink.outage.intervals_until(10.0)


def test_adding_impairments_does_not_change_the_delays():
    plain = network_from_spec("relay", seed=8)
    noisy = network_from_spec("relay+ber=1e-2+bytedrop=0.01", seed=8)
    for net in (plain, noisy):
        for k in range(500):
            net.uplink.send(k * TS, b"12345678")
    assert [r.t_arrival for r in plain.uplink.log] == [r.t_arrival for r in noisy.uplink.log]


def test_deterministic_given_a_seed():
    def run(seed):
        net = network_from_spec("relay+loss=0.05+ber=1e-3+outage=0.2:0.3:hold", seed=seed)
        exchange(net, 10.0)
        return [(r.t_arrival, r.delivered) for r in net.uplink.log + net.downlink.log]

    assert run(1) == run(1)
    assert run(1) != run(2)


def test_random_walk_does_not_depend_on_query_pattern():
    a = RandomWalkDelay(0.08, 0.2, 0.035, rng=3)
    b = RandomWalkDelay(0.08, 0.2, 0.035, rng=3)
    coarse = [a.nominal(t) for t in (30.0, 0.5, 12.345)]
    _ = [b.nominal(t) for t in np.arange(0, 31, 0.001)]
    assert coarse == [b.nominal(t) for t in (30.0, 0.5, 12.345)]


# --------------------------------------------------------------------------- traces


def test_trace_interpolates_and_holds_at_the_ends(tmp_path):
    p = tmp_path / "rtt.csv"
    p.write_text("# recorded on the bench\nt_s,rtt_s\n0,0.1\n\n1,0.3\n2,0.2\n")
    up = network_from_spec(str(p)).uplink  # round trip split equally
    for t, rtt in [(-1.0, 0.1), (0.0, 0.1), (0.5, 0.2), (1.5, 0.25), (2.0, 0.2), (9.0, 0.2)]:
        assert up.true_delay_at(t, nbytes=0) == pytest.approx(rtt / 2, abs=1e-15)


def test_example_relay_trace():
    t, up, down = load_trace(DATA / "relay_trace.csv")
    assert t[0] == 0.0 and t[-1] == 20.0 and len(t) == 21
    assert up[0] == 0.156 and down[1] == 0.092
    net = network_from_spec(str(DATA / "relay_trace.csv"))
    # halfway between the first two rows: (0.156 + 0.095)/2 up, then down at t + up
    d_up = (0.156 + 0.095) / 2
    t2 = 0.5 + d_up
    d_down = 0.155 + (0.092 - 0.155) * t2
    assert net.round_trip_at(0.5) == pytest.approx(d_up + d_down, abs=1e-12)
    assert "relay_trace.csv" in net.describe()
    assert np.all((up + down >= 0.160) & (up + down <= 0.400))  # a relay-like example


@pytest.mark.parametrize(
    "text, needle",
    [
        ("t_s,rtt_s\n0,0.1\n0,0.2\n", "line 3: t_s must be strictly increasing"),
        ("# c\nt_s,rtt_s\n0,0.1\n0,0.1\n", "line 4: t_s must be strictly increasing"),
        ("t_s,rtt_s\n0,0.1\n1,-0.2\n", "line 3: rtt_s must be >= 0"),
        ("t_s,uplink_s,downlink_s\n0,0.1,0.1\n1,0.1,-1\n", "line 3: downlink_s must be >= 0"),
        ("t_s,rtt_s\n0,abc\n", "line 2: rtt_s 'abc' is not a number"),
        ("t_s,rtt_s\n0,nan\n", "line 2: rtt_s must be finite"),
        ("time,rtt\n0,0.1\n", "header is 'time,rtt'"),
        ("t_s,uplink_s,downlink_s\n0,0.1\n", "line 2: expected 3 columns"),
        ("# nothing\n\n", "is empty"),
        ("t_s,rtt_s\n", "no data rows"),
    ],
)
def test_bad_trace_names_the_row(tmp_path, text, needle):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(WncsError) as exc:
        network_from_spec(f"{p}+loss=0.1")
    msg = str(exc.value)
    assert needle in msg and "\n" not in msg and "bad.csv" in msg


# --------------------------------------------------------------------------- specs


@pytest.mark.parametrize(
    "spec, needles",
    [
        ("bluetooth", ['unknown network "bluetooth"', "wired, p2p, relay, fixed:S", ".csv trace"]),
        ("", ["empty network spec", "wired, p2p, relay"]),
        ("p2p+lose=0.1", ['unknown modifier "+lose=0.1"', "+loss=P", "+ber=P", "+outage=RATE:MEAN_S"]),
        ("p2p+loss", ['unknown modifier "+loss"', "+loss=P"]),
        ("p2p+loss=0.1+", ['unknown modifier "+"']),
        ("p2p+loss=1.5", ["+loss needs a probability in [0, 1]", "'1.5'"]),
        ("relay+ber=x", ["+ber needs a probability in [0, 1]"]),
        ("p2p+outage=0.1", ["+outage needs RATE:MEAN_S[:hold|drop]"]),
        ("p2p+outage=0.1:0:hold", ["+outage needs RATE:MEAN_S"]),
        ("p2p+outage=0.1:0.5:keep", ["+outage needs RATE:MEAN_S"]),
        ("p2p+loss=0.1+loss=0.2", ["modifier +loss given twice"]),
        ("p2p+dup=2", ["+dup needs a probability in [0, 1]"]),
        ("p2p+reorder=-0.1", ["+reorder needs a probability in [0, 1]"]),
        ("p2p+blackout=5", ["+blackout needs START:LEN[:hold|drop][:up|down|both]"]),
        ("p2p+blackout=5:0", ["+blackout needs START:LEN", "LEN > 0 s"]),
        ("p2p+blackout=5:1:sideways", ["+blackout needs START:LEN"]),
        ("fixed:abc", ["fixed:S needs a round trip S in seconds >= 0", "fixed:0.3"]),
        ("fixed:-0.1", ["fixed:S needs a round trip S in seconds >= 0"]),
        ("missing/trace.csv", ["network trace missing/trace.csv does not exist", "t_s,rtt_s"]),
    ],
)
def test_bad_spec_is_one_line_error(spec, needles):
    with pytest.raises(WncsError) as exc:
        network_from_spec(spec)
    msg = str(exc.value)
    assert "\n" not in msg
    for n in needles:
        assert n in msg, (n, msg)


def test_describe_is_one_line():
    cases = {
        "p2p": ["round trip 80 ms", "40 ms each way", "no loss", "115200 baud"],
        "relay+loss=0.05": ["160 ms..400 ms", "loss 0.05"],
        "fixed:0.24+outage=0.1:0.5:drop": ["round trip 240 ms", "120 ms each way", "0.1/s", "drop"],
        "wired": ["serialisation only"],
        "p2p+dup=0.1+reorder=0.2+blackout=3:1:drop:down": ["dup 0.1", "reorder 0.2", "blackout 3..4 s (drop, down)"],
    }
    for spec, needles in cases.items():
        text = network_from_spec(spec).describe()
        assert "\n" not in text
        for n in needles:
            assert n in text, (n, text)
