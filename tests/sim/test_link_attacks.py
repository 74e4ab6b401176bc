"""Attacks on the radio link, against the plant nodes that drive the motor.

An attacker in radio range hears every frame and can send any bytes: the CRC, the CRC-extra byte
and the frame layout are public. Two attacks, each against the plant of every target (the generated
C on the host at the Uno's 16-bit and the Due's 32-bit word, the generated MicroPython in the VM,
and the Uno's own firmware in simavr):

* **Forging.** Each sample the attacker reads the sensor frame (the sample number and the echo of the
  last control frame applied), then, before the genuine controller's answer, sends a control frame
  answering that sample with full duty, its sequence number 64 ahead of the echo so that the
  genuine controller's frames look stale. On the unauthenticated link (the thesis's, protocol v2)
  the forger drives the motor; on the authenticated link (v3) no forged frame is applied, every
  genuine one is, and the plant flags LINK_ERRORS.
* **Replay.** The attacker records the genuine control frames of one boot of the plant and, after
  the plant rebooted, plays each back just before the genuine answer to the same sample number.
  The fresh-sample gate alone cannot tell (the sample counter restarted); the tag binds the boot's
  session and the sample's 32-bit index, so on v3 none is applied.

The genuine controller here is the Python codec with the pair's key (``wncs.firmware.protocol.encode``,
bit-exact with the nodes: tests/firmware/test_linkauth.py, the emulated runs).
"""

from __future__ import annotations

import copy
import random

import pytest

import goldens as golden
from wncs.firmware import protocol as P
from wncs.registry import Role
from wncs.sim.nodebuild import EMULATION_KEY, build_node, generate_sources, host_compiler_available
from wncs.sim.node import Node

SAMPLES = 500
FORGED_DUTY = 4095      # full duty: what the attacker wants
GENUINE_DUTY = 1000
LINK_ERRORS = P.PROTOCOL.bit("sensor", "status", "link_errors")

needs_cc = pytest.mark.skipif(not host_compiler_available(), reason="needs the host C/C++ compiler")


def _design(auth: bool) -> dict:
    d = copy.deepcopy(golden.thesis_design())
    d["link"]["auth"] = "chaskey12-32" if auth else "none"
    return d


def forge(proto: P.Protocol, seq: int, answer: int, duty: int, rng: random.Random) -> bytes:
    """A control frame with a valid CRC, made without the key: its tag (v3) is a guess."""
    m = proto.message("control")
    body = bytes([m.header, seq, answer]) + duty.to_bytes(2, "little") + rng.randbytes(m.tag_len)
    return bytes([proto.sync]) + body + P.crc16(body + bytes([proto.crc_extra(m)])).to_bytes(2, "little")


def genuine(proto: P.Protocol, seq: int, sensor: P.Message, duty: int) -> bytes:
    """The genuine controller's answer to ``sensor``."""
    kw = {}
    if proto.tag:
        kw = {"key": EMULATION_KEY, "binds": {"session": sensor["session"], "index": sensor["index"]}}
    return P.encode("control", proto, seq=seq, answer=sensor["sample"], duty=duty, **kw)


class PlantDriver:
    """One plant node and the radio's view of what it sends (every CRC-valid frame)."""

    def __init__(self, node, proto):
        self.node = node
        self.proto = proto
        self.radio = P.Parser(proto, auth=lambda m, frame: P.AUTH_OK)

    def boot(self, session: int) -> None:
        self.node.setup(0, session=session)
        self.t = 0

    def tick(self) -> P.Message:
        """One sample: the plant's tick; its sensor frame."""
        self.t += 20
        msgs = [m for chunk in self.node.step(self.t, tick=40) for m in self.radio.feed(chunk)]
        self.radio._last.clear()
        return [m for m in msgs if m.name == "sensor"][-1]

    def send(self, frame: bytes, dt: int) -> int | None:
        """Push a frame; the duty (Q12) it made the plant write, or None."""
        before = self.node.pwm()[2]
        self.node.step(self.t + dt, rx=frame)
        q12, _, writes = self.node.pwm()
        return q12 if writes != before else None


def _forging(drv: PlantDriver, samples: int = SAMPLES) -> dict:
    rng = random.Random(5)
    drv.boot(0x1234ABCD)
    seq = 0
    out = {"forged": 0, "genuine": 0, "link_errors": 0}
    for _ in range(samples):
        s = drv.tick()
        out["link_errors"] += bool(s["status"] & LINK_ERRORS)
        if drv.send(forge(drv.proto, (s["echo"] + 64) & 0xFF, s["sample"], FORGED_DUTY, rng), 1) == FORGED_DUTY:
            out["forged"] += 1
        seq = (seq + 1) & 0xFF
        if drv.send(genuine(drv.proto, seq, s, GENUINE_DUTY), 2) == GENUINE_DUTY:
            out["genuine"] += 1
    return out


def _replay(drv: PlantDriver, samples: int = 200, controller: bool = True) -> dict:
    """Boot 1: the genuine controller's frames recorded. Boot 2: each replayed at the same sample number,
    before the genuine answer (``controller``) or with the controller off (the replayed duty differs
    from the genuine one, so an applied replay shows)."""
    recorded = {}
    drv.boot(1)
    for k in range(samples):
        s = drv.tick()
        f = genuine(drv.proto, (k + 1) & 0xFF, s, 2000 + k)
        recorded[k] = f
        drv.send(f, 2)
    drv.boot(2)
    out = {"replayed": 0, "genuine": 0}
    for k in range(samples):
        s = drv.tick()
        q = drv.send(recorded[k], 1)
        if q is not None and q == 2000 + k:
            out["replayed"] += 1
        if controller and drv.send(genuine(drv.proto, (k + 101) & 0xFF, s, GENUINE_DUTY), 2) == GENUINE_DUTY:
            out["genuine"] += 1
    return out


def _c_plant(auth: bool, board: str) -> PlantDriver:
    d = _design(auth)
    return PlantDriver(Node(build_node(generate_sources(d, board, Role.PLANT))), P.protocol_for(d))


@needs_cc
@pytest.mark.parametrize("board", ["uno", "due"])
def test_a_forger_drives_the_unauthenticated_plant(board):
    """The attack the authenticated link answers, reproduced on the thesis's link: most of the
    forged frames are applied (the rest fall to the sequence window the forger disturbs itself)."""
    got = _forging(_c_plant(False, board))
    assert got["forged"] >= 0.7 * SAMPLES and got["genuine"] <= 0.3 * SAMPLES, got


@needs_cc
@pytest.mark.parametrize("board", ["uno", "due"])
def test_no_forged_frame_applies_on_the_authenticated_link(board):
    got = _forging(_c_plant(True, board))
    assert got == {"forged": 0, "genuine": SAMPLES, "link_errors": SAMPLES - 1}, got


@needs_cc
@pytest.mark.parametrize("auth, replayed", [(False, 200), (True, 0)])
def test_a_recording_of_an_earlier_boot_drives_only_the_unauthenticated_plant(auth, replayed):
    """The controller off: on v2 a recording of the last run drives the motor sample for sample (the
    sample counter and the parser restarted with the boot); on v3 not one frame of it applies."""
    assert _replay(_c_plant(auth, "uno"), controller=False) == {"replayed": replayed, "genuine": 0}


@needs_cc
@pytest.mark.parametrize("board", ["uno", "due"])
def test_replays_beside_the_genuine_controller_never_apply(board):
    assert _replay(_c_plant(True, board)) == {"replayed": 0, "genuine": 200}


def _mpy_plant(auth: bool) -> PlantDriver:
    from wncs.sim.mpy_node import MpyNode

    d = _design(auth)
    return PlantDriver(MpyNode(generate_sources(d, "pico", Role.PLANT)), P.protocol_for(d))


def _has_vm() -> bool:
    try:
        from wncs.sim.mpy_node import micropython_command

        micropython_command()
        return True
    except Exception:
        return False


@pytest.mark.skipif(not _has_vm(), reason="needs the MicroPython unix port")
def test_the_micropython_plant_applies_no_forged_or_replayed_frame():
    drv = _mpy_plant(True)
    assert _forging(drv, 200) == {"forged": 0, "genuine": 200, "link_errors": 199}
    assert _replay(drv, 100) == {"replayed": 0, "genuine": 100}
    assert _replay(drv, 100, controller=False) == {"replayed": 0, "genuine": 0}


def _simavr_ready() -> bool:
    from wncs.firmware.toolchain import toolchain_available
    from wncs.sim.simavr import simavr_available

    return simavr_available() and toolchain_available("avr-gcc")


@pytest.mark.skipif(not _simavr_ready(), reason="needs simavr (libsimavr-dev) and avr-gcc with the Arduino core")
@pytest.mark.parametrize("auth", [False, True])
def test_the_uno_firmware_in_simavr_under_the_forging_attack(auth):
    """The Uno's own plant firmware: each sample a forged full-duty frame 2 ms after the sensor frame,
    the genuine answer 4 ms after it (its duty alternating, so every application shows on the PWM pin)."""
    from wncs.sim.simavr import AvrChip, build_harness, build_uno_node

    d = _design(auth)
    proto = P.protocol_for(d)
    elf = build_uno_node(d, "plant")[1].elf
    rng = random.Random(9)
    radio = P.Parser(proto, auth=lambda m, frame: P.AUTH_OK)
    byte = 1389                       # one 8N1 byte at 115200 baud, cycles
    levels = {round(q * 255 / 4095) for q in (1000, 1200)}
    with AvrChip(elf, build_harness()) as chip:
        chip.push_edges(list(range(16_000, 100 * 320_000 + 2_000_000, 16_000)))  # the motor turns (50 rps)
        cycle, seq, n = 0, 0, 0
        while n < 100:
            cycle += 40_000          # 2.5 ms steps: each sensor frame is answered within its sample
            chip.run_until(cycle)
            c, v = chip.take_tx()
            for m in radio.feed(bytes(int(x) for x in v)):
                radio._last.clear()
                if m.name != "sensor":
                    continue
                n += 1
                seq = (seq + 1) & 0xFF
                at = int(c[-1]) if len(c) else cycle
                f = forge(proto, (m["echo"] + 64) & 0xFF, m["sample"], FORGED_DUTY, rng)
                g = genuine(proto, seq, m, 1000 + 200 * (n % 2))
                chip.push_rx(f, [at + 32_000 + i * byte for i in range(len(f))])
                chip.push_rx(g, [at + 64_000 + i * byte for i in range(len(g))])
        pc, pwm = chip.take_pwm()
    # the share of the run the motor spent at the forger's full duty
    ends = list(pc[1:]) + [cycle]
    at_full = sum(int(e) - int(b) for b, e, x in zip(pc, ends, pwm) if int(x) == 255) / cycle
    genuine_changes = int(sum(1 for x in pwm if int(x) in levels))
    if auth:
        assert at_full == 0 and genuine_changes >= 95, (at_full, genuine_changes)
    else:
        assert at_full > 0.5, at_full
