"""No stale actuation: the generated Uno plant node applies only answers to recent samples.

The plant node (generated sources, host board layer) is driven frame by frame through
:class:`wncs.sim.emulator.Node`; the control frames are built with the Python codec, so each test
says exactly which sample a frame answers. The plant's rule (``firmware/wncs_fresh.h``): a control
frame is applied only if it answers one of the last ``WNCS_ANSWER_MAX_AGE`` samples sent, newer than
the sample the last applied frame answered, and sent after a failsafe stop. Every test runs on the
thesis's link (protocol v2) and on the authenticated one (v3), whose control frames are tagged for the
sample they answer (the latest sent with that sample number): the gate's rules are the same.
"""

from __future__ import annotations

import math

import pytest

from wncs.design.config import load_config
from wncs.design.pipeline import build_design
from wncs.firmware import protocol as P
from wncs.registry import TABLE_MAX_MS
from wncs.sim.emulator import Node, build_node, generate_sources, host_compiler_available
from wncs.sim.nodebuild import EMULATION_KEY

pytestmark = pytest.mark.skipif(not host_compiler_available(), reason="needs the host gcc/g++")


@pytest.fixture(scope="module", params=["none", "chaskey12-32"])
def design(request):
    d = build_design(load_config())
    d["link"]["auth"] = request.param
    return d


@pytest.fixture(scope="module")
def plant_lib(design, tmp_path_factory):
    bdir = str(tmp_path_factory.mktemp("wncs-build"))
    return build_node(generate_sources(design, "uno", "plant", build_dir=bdir), bdir)


class Plant:
    """The plant node with a clock: ``tick()`` raises a sample, ``rx()`` delivers control frames."""

    def __init__(self, lib, design):
        self.node = Node(lib)
        self.proto = P.protocol_for(design)
        self.ts_ms = int(round(design["ts"] * 1000))
        self.stop_after = int(design["link"]["missed_frames_stop"])
        self.node.capture(0, False)
        self.node.setup(0)
        self.t = 0
        self.samples: list[int] = []  # sample numbers sent, in order
        self.status: list[int] = []

    def tick(self, counts: int = 100) -> dict:
        self.t += self.ts_ms
        out = self.node.step(self.t, None, counts)
        (frame,) = out
        m = P.decode(frame, self.proto)
        self.samples.append(m["sample"])
        self.status.append(m["status"])
        return m

    def rx(self, *frames: bytes) -> None:
        self.node.step(self.t + 1, b"".join(frames))

    @property
    def duty(self) -> int:
        return self.node.pwm()[0]

    @property
    def writes(self) -> int:
        return self.node.pwm()[2]

    def close(self):
        self.node.close()

    def control(self, seq: int, answer: int, duty: int) -> bytes:
        """A control frame answering sample number ``answer``; on the authenticated link tagged for the latest
        sample sent with that number (session 1: the host board's)."""
        kw = {}
        if self.proto.tag:
            index = max((k for k, s in enumerate(self.samples) if s == answer & 0xFF), default=answer & 0xFF)
            kw = {"key": EMULATION_KEY, "binds": {"session": 1, "index": index}}
        return P.encode("control", self.proto, seq=seq & 0xFF, answer=answer & 0xFF, duty=duty, **kw)


@pytest.fixture
def plant(plant_lib, design):
    p = Plant(plant_lib, design)
    yield p
    p.close()


STOPPED = P.PROTOCOL.bit("sensor", "status", "stopped")


def test_stale_burst_after_a_failsafe_stop_never_restarts_the_motor(plant):
    """The issue's reproduction: seq 1..10 applied, silence -> PWM 0, then old frames seq 3, 4 -> must stay 0."""
    sent = {}
    for seq in range(1, 11):
        m = plant.tick()
        sent[seq] = plant.control(seq, m["sample"], 4000 if seq in (3, 4) else 2000 + seq)
        plant.rx(sent[seq])
        assert plant.duty == (4000 if seq in (3, 4) else 2000 + seq)
    # silence: the failsafe stops the motor on the (missed_frames_stop + 1)-th tick without control
    for _ in range(plant.stop_after + 3):
        plant.tick()
    assert plant.duty == 0 and plant.status[-1] & STOPPED
    writes = plant.writes
    plant.rx(sent[3], sent[4])          # the held-back frames arrive late, as one burst
    assert plant.duty == 0
    plant.rx(*sent.values())            # the whole history replayed: still nothing
    assert plant.duty == 0 and plant.writes == writes
    m = plant.tick()
    assert m["status"] & STOPPED and m["status"] & P.PROTOCOL.bit("sensor", "status", "link_errors")
    # a controller that restarted its seq and answers a sample sent during the silence, before the
    # stop (recent, never answered, newer than the last applied answer) is refused too ...
    stop_tick = 10 + plant.stop_after + 1  # ticks: 10 answered, then the stop on the next silent one
    assert plant.status[stop_tick - 2] & STOPPED == 0 and plant.status[stop_tick - 1] & STOPPED
    plant.rx(plant.control(1, plant.samples[stop_tick - 2], 3000))
    assert plant.duty == 0
    # ... and a fresh answer (to the sample just sent) restarts the motor
    plant.rx(plant.control(2, m["sample"], 3000))
    assert plant.duty == 3000
    assert not (plant.tick()["status"] & STOPPED)


def test_duplicated_and_reordered_frames_are_refused(plant):
    m1 = plant.tick()
    m2 = plant.tick()
    plant.rx(plant.control(1, m1["sample"], 1000))
    assert plant.duty == 1000
    w = plant.writes
    plant.rx(plant.control(1, m1["sample"], 1000))   # duplicate
    plant.rx(plant.control(7, m1["sample"], 3333))   # same answer, other seq (the parser would take it)
    assert plant.writes == w and plant.duty == 1000
    # reordered: the answer to m3 overtakes the answer to m2; the later-arriving older one is refused
    m3 = plant.tick()
    plant.rx(plant.control(9, m3["sample"], 3000))
    assert plant.duty == 3000
    plant.rx(plant.control(8, m2["sample"], 2000))   # stale seq and older answer
    plant.rx(plant.control(10, m2["sample"], 2000))  # fresh seq, older answer: the answer gate alone refuses it
    assert plant.duty == 3000


def test_answers_older_than_the_rtt_clamp_are_refused(plant, design):
    ts_ms = int(round(design["ts"] * 1000))
    max_age = math.ceil(TABLE_MAX_MS / ts_ms)  # WNCS_ANSWER_MAX_AGE: the RTT clamp in samples
    assert max_age == 26
    # keep the motor under control (answer each sample at once), then answer an old one
    seq = 0
    first = None
    for k in range(max_age + 3):
        m = plant.tick()
        if first is None:
            first = m["sample"]
            seq += 1
            plant.rx(plant.control(seq, m["sample"], 500))
    # the last sample sent is first + max_age + 2; an answer to first + 2 is max_age old: accepted;
    # it must be newer than the last applied answer (first): it is
    seq += 1
    plant.rx(plant.control(seq, first + 1, 600))     # max_age + 1 old: refused
    assert plant.duty == 0                     # the watchdog stopped the motor meanwhile (no control)
    # restart fresh, then check the age window on a running motor
    m = plant.tick()
    seq += 1
    plant.rx(plant.control(seq, m["sample"], 700))
    assert plant.duty == 700
    base = plant.samples[-1]
    for _ in range(4):  # fewer than missed_frames_stop: still running
        plant.tick()
    seq += 1
    plant.rx(plant.control(seq, base + 4, 800))      # 0 samples old: applied
    assert plant.duty == 800
    seq += 1
    plant.rx(plant.control(seq, base + 5, 900))      # a sample not sent yet: refused
    assert plant.duty == 800


def test_unsent_and_wrapped_answers(plant):
    plant.rx(plant.control(1, 0, 1234))              # nothing sent yet
    assert plant.duty == 0
    # 300 samples under control: the 8-bit sample number wraps, the 32-bit count does not
    for k in range(300):
        m = plant.tick()
        plant.rx(plant.control(k + 2, m["sample"], 1000 + (k % 7)))
        assert plant.duty == 1000 + (k % 7)
    assert plant.samples[255] == 255 and plant.samples[256] == 0
    # an answer to the sample with the same low byte 256 samples ago is mapped to the recent one
    # (age 0): it is not newer than the last applied one, so refused
    plant.rx(plant.control(302, plant.samples[-1], 2222))
    assert plant.duty == 1000 + (299 % 7)
