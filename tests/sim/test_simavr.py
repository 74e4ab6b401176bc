"""The generated Uno firmware on simavr's ATmega328P (wncs.sim.simavr, firmware/simavr/wncs_simavr.c).

Both nodes are built exactly as for the board (avr-gcc, the Arduino AVR core, LTO) and run
unchanged; the harness drives INT0, the link UART and reads the PWM registers. Every test uses the
real toolchains and libsimavr; they are skipped, with the reason, where those are missing.
"""

from __future__ import annotations

import copy

import math
import subprocess

import numpy as np
import pytest

from avr_program import NEEDS_CHIP, case_loop, run_program, write_cases
from wncs.design.config import default_config
from wncs.firmware.avr_uart import usart_setting_best
from wncs.firmware.boards import load_board
from wncs.firmware.linkrate import good_rates
from wncs.firmware.logformat import log_fields
from wncs.firmware.protocol import PROTOCOL, decode, encode
from wncs.registry import Role
from wncs.sim import scenarios
from wncs.sim.cosim import simulate
from wncs.sim.node import Node
from wncs.sim.nodebuild import build_node, host_compiler_available
from wncs.sim.simavr import F_CPU, AvrChip, build_harness, build_uno_node, elf_labels, mark_control_law, \
    mark_controller_step, simulate_simavr

pytestmark = NEEDS_CHIP

TS_CYCLES = 320_000         # 20 ms at 16 MHz
LINK_BAUD = int(default_config()["link"]["baud"])   # the default design's link.baud (57600)
LINK_UART = usart_setting_best(16_000_000, LINK_BAUD)  # what the link driver sets: U2X0, UBRR0 34
BYTE_CYCLES = round(10 * 16_000_000 / LINK_UART.actual)  # one 8N1 byte at that rate, cycles (2,800)
SLOT_RPS = 2.5              # one encoder count per 20 ms sample at 20 slots, rps


@pytest.fixture(scope="module")
def design():
    from wncs.design.pipeline import load_design

    return load_design(None)


@pytest.fixture(scope="module")
def harness(tmp_path_factory):
    return build_harness()


@pytest.fixture(scope="module")
def plant_elf(design):
    return build_uno_node(design, "plant")[1].elf


@pytest.fixture(scope="module")
def ctrl_node(design):
    return build_uno_node(design, "controller", "adaptive-smith", "dfr")


def _sensor(k, counts=40, echo=0, hold=5, status=0):
    return encode("sensor", sample=k & 0xFF, counts=counts, echo=echo, hold_ms=hold, status=status)


def _control(k, duty):
    """Control frame k, pushed ~5.6 ms after the k-th 20 ms boundary: it answers sample k - 2, a sample
    the plant has surely sent by then (protocol v2: the plant applies only answers to its recent samples)."""
    return encode("control", seq=k & 0xFF, answer=(k - 2) & 0xFF, duty=duty)


def _push_frame(chip, frame, end):
    chip.push_rx(frame, [end - (len(frame) - 1 - i) * BYTE_CYCLES for i in range(len(frame))])


def _frames(values, name):
    """Split a TX byte stream into frames of one message type (they are back to back, never mixed)."""
    n = PROTOCOL.message(name).frame_len
    data = bytes(int(v) for v in values)
    assert len(data) % n == 0, f"the {name} stream is not whole frames: {len(data)} bytes"
    return [decode(data[i:i + n]) for i in range(0, len(data), n)]


class _ControlStream:
    """The controller's TX bytes as control frames, across take_tx() windows: a frame sent for a predicted
    sample (wncs_ctrl_on_time) may still be on the wire when a window ends."""

    def __init__(self):
        self.buf = bytearray()
        self.n = PROTOCOL.message("control").frame_len

    def feed(self, values) -> list:
        self.buf += bytes(int(v) for v in values)
        k = len(self.buf) - len(self.buf) % self.n
        whole, self.buf = bytes(self.buf[:k]), self.buf[k:]
        return _frames(whole, "control")


# ---------------------------------------------------------------------------- closed loop


@pytest.mark.parametrize("name", ["adaptive-dfr-240", "pi-80"])
def test_simavr_agrees_with_host_emulator(design, harness, name):
    """The closed loop on simavr and on the host emulator: measured speed within one encoder step RMS.

    Both run the same generated sources for the Uno over the same link model and seed; they
    differ in what the host emulator abstracts (UART byte timing, the tick's phase, millis() of
    the real Timer0, edge timing of the encoder), so single samples may differ by a count; the RMS
    over the run must stay under one count (2.5 rps), and the IAE within 2 %.
    """
    cfg = scenarios.sim_config(name, design, board="uno", duration=5.0)
    a = simulate_simavr(cfg)
    b = simulate(cfg)
    # rows matched by plant sample (tick) index: the AVR's millis() (Timer0) may read 1 ms off the host's
    common, ia, ib = np.intersect1d(a.sample, b.sample, return_indices=True)
    assert len(common) >= 0.95 * min(len(a.t), len(b.t)), "the two runs do not answer the same samples"
    rms = math.sqrt(float(np.mean((a.y[ia] - b.y[ib]) ** 2)))
    assert rms <= SLOT_RPS, f"speed RMS difference {rms:.3f} rps exceeds one encoder step"
    ma, mb = scenarios.evaluate(a, design), scenarios.evaluate(b, design)
    assert ma.iae == pytest.approx(mb.iae, rel=0.02)
    sv = a.counters["simavr"]
    for node in ("plant", "controller"):
        assert sv[node]["rx_overruns"] == 0 and sv[node]["late_bytes"] == 0
        assert sv[node]["resets"] == 0


@pytest.mark.parametrize("baud", [r.baud for r in good_rates(load_board("uno")) if r.baud >= 19200])
def test_closed_loop_at_every_good_rate_of_the_uno(design, harness, baud):
    """Both nodes at each HC-05 rate the Uno makes within 1 % (57600, 38400, 19200): every frame goes
    out and comes in (no reset, no overrun, no late byte, 95 % of the control frames' bytes received: the
    first frames answer the BOOT samples), and the loop settles on the setpoint (the last second within one
    encoder count, 2.5 rps, on average). A harness that took the UART's transmit pump for its receive timer
    (both are simavr cycle timers of the UART, docs/simavr.md) stalls the transmitter at these rates: the
    plant waits on its full ring until the watchdog resets it, every 0.4 s. (The transient is not compared across
    rates: the thesis's anti-windup sets I to its threshold when u saturates, so whether the first samples
    reach 255 by one count, a matter of the frames' timing, changes the overshoot from 30 % to 75 %.)"""
    d = copy.deepcopy(design)
    d["link"]["baud"] = baud
    a = simulate_simavr(scenarios.sim_config("pi-80", d, board="uno", duration=3.0))
    sv = a.counters["simavr"]
    for node in ("plant", "controller"):
        assert sv[node]["resets"] == 0 and sv[node]["rx_overruns"] == 0 and sv[node]["late_bytes"] == 0
    assert sv["plant"]["rx_raised"] >= 0.95 * 3.0 / 0.02 * PROTOCOL.message("control").frame_len
    last = a.t >= a.t[-1] - 1.0
    assert float(np.mean(np.abs(a.y[last] - a.r[last]))) <= SLOT_RPS


@pytest.mark.parametrize("overrun", [0.5, 0.005])
def test_the_uno_controller_reports_its_own_step_time(design, harness, overrun):
    """The Uno controller's log carries its longest loop() (step_max_us, micros() on the chip's Timer0) and the
    loops past sampling.overrun of Ts (overruns). Its longest loop is at least its step (1,726 cycles at the
    least in bench/bench_cycles.py: 108 us) and far below Ts/2: at the default 0.5 (10 ms) none is counted. At
    0.005 (100 us, below every stepping loop) at least one a logged sample is."""
    d = copy.deepcopy(design)
    d["timing"]["overrun"] = overrun
    a = simulate_simavr(scenarios.sim_config("pi-80", d, board="uno", duration=3.0))
    c = a.counters
    assert 108 <= c["controller_step_max_us"] <= 2000, c["controller_step_max_us"]
    if overrun == 0.5:
        assert c["controller_overruns"] == 0
    else:
        assert c["controller_overruns"] >= len(a.t) >= 100


# ---------------------------------------------------------------------------- plant node


def test_tick_is_exactly_20_ms(plant_elf, harness):
    """Timer2 interrupts every 16,000 cycles (1 ms) exactly, and a sensor frame follows every 20th one
    within the loop's latency, without drift."""
    with AvrChip(plant_elf, harness) as chip:
        chip.run_until(F_CPU)  # 1 s
        n, _, _, first, last = chip.isr_stats()[7]  # TIMER2_COMPA
        # the compare match is exact; the ISR is entered when the current instruction ends, or when
        # loop() leaves an interrupts-off section (millis(): in, cli, 4 lds, out = 11 cycles; the
        # tick's 16-bit read is shorter), so an entry is late by at most 11 + 5 (the longest
        # instruction) cycles; a drift above 1 ppm (16 cycles in the second's 16 M) would show.
        # What bounds it: the main context's longest interrupts-off stretch plus one instruction. An
        # entry that meets another ISR in progress (the AVR does not nest them: Timer0's millis() tick,
        # INT0, USART RX/UDRE, each well under 100 cycles) waits for its RETI too; the first and last
        # entries of this run meet none (the plant's step is not the controller's).
        assert abs((last - first) - (n - 1) * 16_000) <= 16, "Timer2 compare interrupts are not 1 ms apart"
        assert n in (999, 1000)
        c, v = chip.take_tx()
        flen = PROTOCOL.message("sensor").frame_len
        starts = c[::flen]
        assert len(starts) == 49 or len(starts) == 50
        tick = first + 19 * 16_000 + np.arange(len(starts)) * TS_CYCLES  # 20th ms of each sample
        lat = starts - tick
        assert np.all(lat >= 0) and np.all(lat < 2_000), f"frame latency after the tick {lat.min()}..{lat.max()} cycles"
        assert [f["sample"] for f in _frames(v, "sensor")] == list(range(len(starts)))


def test_encoder_counts_exact_at_top_speed_with_link_traffic(design, plant_elf, harness):
    """At the motor's top speed (K*255/a rps, 20 slots) every edge is counted in the right sample,
    while control frames arrive every sample and the PWM is written."""
    num, den = design["plant"]["num"], design["plant"]["den"]
    top = num[-1] / den[-1] * 255  # rps at full duty (steady state)
    period = F_CPU / (top * 20)
    period = int(period) + 0.37    # not commensurate with the tick: edges fall everywhere in a sample
    with AvrChip(plant_elf, harness) as chip:
        chip.run_until(40_000)  # set-up done, Timer2 running
        first_tick = chip.isr_stats()[7][3]
        ticks = first_tick + 19 * 16_000 + np.arange(24) * TS_CYCLES  # the 20th ms of each sample
        edges = np.arange(40_000, 24 * TS_CYCLES, period).round().astype(np.int64)
        # an edge within a few cycles of the tick may land in either sample (ISR latency): leave those out
        edges = edges[np.min(np.abs(edges[:, None] - ticks[None, :]), axis=1) > 200]
        chip.push_edges(edges.tolist())
        for k in range(1, 24):
            _push_frame(chip, _control(k, 4095), k * TS_CYCLES + 90_000)
        chip.run_until(24 * TS_CYCLES)
        _, v = chip.take_tx()
        frames = _frames(v, "sensor")
        assert chip.pwm == 255
    ticks = ticks[:len(frames)]
    expected = np.diff(np.concatenate([[0], np.searchsorted(edges, ticks, side="left")]))
    got = np.array([f["counts"] for f in frames])
    # the first sample starts with the INT0 set-up, before the first tick: compare from the second on
    assert len(got) >= 22 and got[1:].tolist() == expected[1:].tolist()
    assert expected[3] >= int(TS_CYCLES / period)


def _spin(chip, start, end, period=16_000):
    """Encoder edges from cycle ``start`` to ``end``, one every ``period`` cycles (1 ms: 50 rps at 20 slots)."""
    chip.push_edges(list(range(start + period, end, period)))


@pytest.mark.parametrize("n_stop", [None, 254])
def test_failsafe_stops_the_motor_without_control(design, plant_elf, harness, n_stop):
    """After the last control frame the plant holds the duty for WNCS_MISSED_FRAMES_STOP samples
    (link.failsafe_s), then writes PWM 0 and flags STOPPED (thesis 3.10; docs/firmware safety): the
    design's, and the largest the design ABI allows (254: the 8-bit counter must still exceed it)."""
    if n_stop is None:
        n_stop = int(design["link"]["missed_frames_stop"])
    else:
        design = copy.deepcopy(design)
        design["link"]["missed_frames_stop"] = n_stop
        plant_elf = build_uno_node(design, "plant")[1].elf
    with AvrChip(plant_elf, harness) as chip:
        _spin(chip, 0, (14 + n_stop) * TS_CYCLES)   # the motor turns: the failsafe, not the interlock, stops it
        for k in range(1, 11):
            _push_frame(chip, _control(k, 2048), k * TS_CYCLES + 90_000)
        chip.run_until(11 * TS_CYCLES)
        assert chip.pwm == 128  # Q12 2048 -> round(2048 * 255 / 4095)
        last = 10 * TS_CYCLES + 90_000
        chip.run_until((13 + n_stop) * TS_CYCLES)
        pc, pv = chip.take_pwm()
        stop = pc[(pv == 0) & (pc > last)]
        assert stop.size, "the plant never stopped the motor"
        held = (stop[0] - last) / TS_CYCLES
        assert n_stop <= held <= n_stop + 2, f"stopped {held:.2f} samples after the last control frame ({n_stop} missed allowed)"
        _, v = chip.take_tx()
        st = [f["status"] for f in _frames(v, "sensor")]
        assert st[-1] & PROTOCOL.bit("sensor", "status", "stopped")


def _arms_watchdog(elf) -> bool:
    dis = subprocess.run(["avr-objdump", "-d", str(elf)], capture_output=True, text=True).stdout
    return "\twdr" in dis


def test_watchdog_resets_a_hung_plant(plant_elf, harness):
    """A plant whose loop hangs is reset by the hardware watchdog (simavr models the WDT) and comes
    back with the motor off (skipped, with the reason, for a firmware that does not arm the WDT)."""
    if not _arms_watchdog(plant_elf):
        pytest.skip("the plant firmware does not arm the watchdog (no wdr instruction)")
    with AvrChip(plant_elf, harness) as chip:
        for k in range(1, 6):
            _push_frame(chip, _control(k, 2048), k * TS_CYCLES + 90_000)
        chip.run_until(6 * TS_CYCLES)
        assert chip.pwm > 0
        chip.hang()
        t_hang = chip.cycle
        chip.run_until(6 * TS_CYCLES + 2 * F_CPU)  # the longest WDT period is 8 s; the nodes use <= 2 s
        cnt = chip.counters()
        assert cnt["resets"] >= 1 and cnt["last_mcusr"] & 0x08, "no watchdog reset (WDRF)"
        # the plant arms the WDT at 250 ms (WDTO_250MS; the oscillator is +-10 %)
        assert 0.2 * F_CPU <= cnt["last_reset_cycle"] - t_hang <= 0.3 * F_CPU, cnt["last_reset_cycle"] - t_hang
        chip.run_until(chip.cycle + F_CPU // 20)  # run_until stops at the reset: let setup() run
        assert chip.pwm <= 0
        assert chip.counters()["resets"] == cnt["resets"]  # MCUSR cleared and the WDT disabled early: no reset loop


# ---------------------------------------------------------------------------- controller node


def _feed_controller(elf, harness, periods):
    flen = PROTOCOL.message("sensor").frame_len
    with AvrChip(elf, harness) as chip:
        chip.log_pin(11, 115200)
        chip.run_until(F_CPU // 10)
        t = F_CPU // 10
        for k, period in enumerate(periods):
            t += period
            _push_frame(chip, _sensor(k, echo=0), t)
        chip.run_until(t + 3 * TS_CYCLES)
        cnt = chip.counters()
        cnt["ring_overruns"] = chip.peek(chip.data_symbol("wncs_link_rx_overruns"))  # the driver's count
        _, v = chip.take_tx()
        clen, more = PROTOCOL.message("control").frame_len, 0
        while len(v) % clen and more < 20:   # a prediction's frame on the wire at the end: let it finish
            chip.run_until(chip.cycle + F_CPU // 1000)
            v = np.concatenate([v, chip.take_tx()[1]])
            more += 1
        _, lv = chip.take_log()
    return cnt, _frames(v, "control"), bytes(int(x) for x in lv).decode("ascii", "replace"), flen


def test_uart_never_overruns_at_the_link_rate(ctrl_node, harness):
    """One sensor frame per sample, arrivals jittered by up to +-5 ms, with the log running: no
    hardware overrun (a byte ending while two are unread), every sample answered exactly once (by its
    frame, or by a prediction where the jitter made the frame overdue: then the frame sends nothing),
    every log line whole. After the last frame the next samples are overdue: predicted and answered."""
    rng = np.random.default_rng(3)
    jitter = rng.integers(-80_000, 80_000, 150)
    periods = (TS_CYCLES + np.diff(np.concatenate([[0], jitter]))).tolist()
    cnt, frames, log, flen = _feed_controller(ctrl_node[1].elf, harness, periods)
    assert cnt["rx_overruns"] == 0 and cnt["ring_overruns"] == 0 and cnt["rx_raised"] == len(periods) * flen
    answers = [f["answer"] for f in frames]
    assert answers == list(range(len(answers))) and len(answers) >= len(periods)
    assert [f["seq"] for f in frames] == list(range(1, len(frames) + 1))
    logged = log.count("\n") - 1                    # data lines (one header)
    assert cnt["log_framing_errors"] == 0 and logged >= len(periods) - 3     # measured samples only


def test_uart_burst_after_a_hold_outage_is_parsed_and_not_stepped(ctrl_node, harness):
    """Six frames back to back (what the link delivers when a 'hold' outage ends): no overrun, every
    frame parsed and answered, the PI stepped on none of them (each comes less than Ts/4 after the
    previous one: the model steps with it, the answer repeats the duty in use, no log line), and the
    loop goes on with the next frame on time. The log is deferred (firmware/wncs_log.h) and sent only while no
    link byte waits, so the burst is parsed as it arrives (a log printed in the step would block ~3.5 ms per
    frame and overflow the 32-byte RX ring)."""
    flen = PROTOCOL.message("sensor").frame_len
    periods = [TS_CYCLES] * 20 + [flen * BYTE_CYCLES] * 6 + [TS_CYCLES] * 20
    cnt, frames, log, _ = _feed_controller(ctrl_node[1].elf, harness, periods)
    assert cnt["rx_overruns"] == 0, "hardware overrun"
    assert cnt["ring_overruns"] == 0, "receive ring overrun"
    answers = [f["answer"] for f in frames]
    assert answers[:len(periods)] == list(range(len(periods))), answers
    assert all(f["duty"] == frames[19]["duty"] for f in frames[20:26])     # the burst: the duty in use
    n_cols = len(log_fields(Role.CONTROLLER))
    lines = [ln.split(",") for ln in log.splitlines() if ln.count(",") == n_cols - 1 and ln[:1].isdigit()]
    assert [int(x[1]) for x in lines[:40]] == list(range(20)) + list(range(26, 46))   # no line for the burst


#: USART0 registers in the data space (ATmega328P)
UCSR0A, UCSR0B, UCSR0C, UBRR0L, UBRR0H = 0xC0, 0xC1, 0xC2, 0xC4, 0xC5


@pytest.mark.parametrize("node", ["plant", "controller"])
def test_link_driver_sets_up_usart0_at_the_nearest_setting(design, plant_elf, ctrl_node, harness, node):
    """The board layer's own driver (templates/boards/uno_link_uart.h.j2): after setup() USART0 runs 8N1 at
    the nearest setting for the design's rate (57600: U2X0, UBRR0 = 34, where the core's rule takes normal
    speed, +2.12 %), receive interrupt on, and the plant's sensor frame leaves at the line rate: one byte per
    simavr byte time (11 bits, docs/simavr.md), +-2 %."""
    elf = plant_elf if node == "plant" else ctrl_node[1].elf
    with AvrChip(elf, harness) as chip:
        chip.run_until(F_CPU // 10)
        assert chip.peek(UBRR0L) | chip.peek(UBRR0H) << 8 == LINK_UART.ubrr == 34
        assert chip.peek(UCSR0A) & 0x02 and LINK_UART.u2x  # U2X0
        assert chip.peek(UCSR0C) == 0x06           # UCSZ01 | UCSZ00: 8 data bits, no parity, 1 stop bit
        assert chip.peek(UCSR0B) & 0x98 == 0x98    # RXCIE0 | RXEN0 | TXEN0
        if node == "plant":
            chip.run_until(F_CPU // 2)
            c, _ = chip.take_tx()
            gaps = np.diff(c)[np.diff(c) < 10_000]
            assert gaps.size > 100 and np.median(gaps) == pytest.approx(11 * F_CPU / LINK_UART.actual, rel=0.02)


def test_link_driver_counts_a_full_receive_ring(ctrl_node, harness):
    """A main loop that stops reading (frozen, interrupts still running) while 40 bytes arrive: the receive
    interrupt keeps the first WNCS_LINK_RX_RING (32) and counts the other 8 in wncs_link_rx_overruns; no
    hardware overrun, since the interrupt always empties UDR0."""
    from wncs.sim.simavr import elf_labels

    # freeze the main context where it re-runs a harmless load (the hang repeats one instruction): the first
    # instruction of an available() poll, the load of the ring's head
    polls = set(elf_labels(ctrl_node[1].elf, ("wncs_link_avail_",)).values())
    with AvrChip(ctrl_node[1].elf, harness) as chip:
        chip.run_until(F_CPU // 10)
        at = chip.data_symbol("wncs_link_rx_overruns")
        assert chip.peek(at) == 0
        while chip.pc not in polls:
            chip.run_until(chip.cycle + 1)
        chip.hang()
        t = chip.cycle + 10_000
        chip.push_rx(bytes(range(40)), [t + i * BYTE_CYCLES for i in range(40)])
        chip.run_until(t + 41 * BYTE_CYCLES)
        assert chip.peek(at) == 8
        assert chip.counters()["rx_overruns"] == 0 and chip.counters()["rx_raised"] == 40


@pytest.fixture(scope="module")
def controller_steps(ctrl_node, harness):
    """The whole step (parse, RTT, predictor, PI, encode, send; the log excluded) of 200 sensor frames on the
    real sketch, from the profiler (wncs.sim.simavr.mark_controller_step), with saturated counts on purpose."""
    _, build = ctrl_node
    flen = PROTOCOL.message("sensor").frame_len
    with AvrChip(build.elf, harness) as chip:
        mark_controller_step(chip)
        chip.run_until(F_CPU // 10)
        seq, steps, tx = 0, [], _ControlStream()
        for k in range(200):
            counts = 0xFFFF if k % 37 == 5 else (0 if k % 11 == 3 else 40 + k % 9)  # saturation on purpose
            end = F_CPU // 10 + k * TS_CYCLES + 50_000
            _push_frame(chip, _sensor(k, counts=counts, echo=seq), end)
            chip.run_until(end + 150_000)
            _, v = chip.take_tx()
            got = tx.feed(v)
            if got:
                seq = got[-1]["seq"]
            _, cyc = chip.take_profile()
            assert len(cyc) == flen
            steps.append(int(cyc.sum()))
    return steps


def test_controller_step_within_its_guard(controller_steps):
    """The whole step on the real sketch stays below its guard: a regression check, not the budget (the budget,
    2,500 cycles mean and 3,000 max, is bench/bench_cycles.py's, which prints the figures). The guard, 2,250
    cycles, is about 6 % above the largest step these inputs (saturated counts on purpose) reach."""
    guard = 2_250
    assert max(controller_steps) <= guard, f"step max {max(controller_steps)} cycles > guard {guard}"


@pytest.fixture(scope="module")
def law_cycles(ctrl_node, harness):
    """The control law (RTT + adaptive Smith DFR + PI) of each of 200 sensor frames on the real sketch, measured
    between its WNCS_LAW_MARK labels (wncs.sim.simavr.mark_control_law), the inputs of controller_steps; and the
    number of intervals per frame."""
    _, build = ctrl_node
    with AvrChip(build.elf, harness) as chip:
        pairs = mark_control_law(chip)
        chip.run_until(F_CPU // 10)
        seq, law, spans, tx = 0, [], [], _ControlStream()
        for k in range(200):
            counts = 0xFFFF if k % 37 == 5 else (0 if k % 11 == 3 else 40 + k % 9)
            end = F_CPU // 10 + k * TS_CYCLES + 50_000
            _push_frame(chip, _sensor(k, counts=counts, echo=seq), end)
            chip.run_until(end + 150_000)
            got = tx.feed(chip.take_tx()[1])
            if got:
                seq = got[-1]["seq"]
            _, cyc = chip.take_profile()
            law.append(int(cyc.sum()))
            spans.append(len(cyc))
    return pairs, law, spans


def test_control_law_marks_cost_nothing(ctrl_node, tmp_path):
    """WNCS_LAW_MARK's labels emit no instruction and change no code: the controller's .text is byte-identical
    to the same project built with -DWNCS_NO_LAW_MARKS (the labels out), so the control law is measured on the
    board's own program."""
    import shutil

    from wncs.firmware.toolchain import build_avr_project

    proj, build = ctrl_node
    copy = tmp_path / "proj"
    shutil.copytree(proj, copy)
    ini = copy / "platformio.ini"
    ini.write_text(ini.read_text().replace("build_flags =", "build_flags = -DWNCS_NO_LAW_MARKS", 1))
    bare = build_avr_project(copy, tmp_path / "build")

    from wncs.firmware.toolchain import elf_image as text

    assert elf_labels(bare.elf, ("wncs_law_",)) == {}
    assert len(elf_labels(build.elf, ("wncs_law_on_",))) >= 5
    assert text(bare.elf) == text(build.elf)


def test_control_law_within_its_guard(law_cycles):
    """The control law measured between its labels: every frame of a sensor sample runs the five intervals (RTT
    receive; RTT sample .. predictor; PI; RTT send; predictor's sent), and stays below its guard, 740 cycles,
    about 6 % above the largest these inputs reach (the budget, 800, is bench/bench_cycles.py's)."""
    pairs, law, spans = law_cycles
    assert pairs >= 5 and set(spans) == {5}
    assert max(law) <= 740, f"control law max {max(law)} cycles"
    # (the plain PI's law is ~245 cycles: a frame below 400 has lost the predictor from between the marks)
    assert min(law) >= 400, f"control law min {min(law)} cycles: the marks no longer enclose the law?"


def test_controller_bit_identical_to_host_build(design, ctrl_node, harness):
    """The same generated controller on simavr and compiled for the host: identical control frames
    and log lines over 2,000 sensor frames with bit errors, garbage bytes, outages and saturated
    counts. The host node gets each frame at the AVR's own millis() (Timer0's, read from SRAM) and
    runs its loop every millisecond in between, as the AVR's loop polls."""
    if not host_compiler_available():
        pytest.skip("needs the host C/C++ compilers")
    proj, build = ctrl_node
    host = Node(build_node(proj))
    rng = np.random.default_rng(7)
    avr_tx, host_tx = bytearray(), bytearray()
    avr_log = bytearray()
    n_frames = 2000
    with AvrChip(build.elf, harness) as chip:
        chip.log_pin(11, 115200)
        chip.run_until(F_CPU // 10)
        millis_at = chip.data_symbol("timer0_millis")
        t0_at = chip.data_symbol("wncs_t0_ms")
        ms = lambda a: sum(chip.peek(a + i) << (8 * i) for i in range(4))  # noqa: E731
        host.setup(ms(t0_at))
        ovf0 = chip.isr_stats()[16][3]  # TIMER0_OVF: millis() changes only at these, 16,384 cycles apart
        seq, prev_ms, k, t = 0, ms(t0_at), 0, F_CPU // 10
        tx = _ControlStream()
        outages = garbage = flips = sats = 0
        for i in range(n_frames):
            t += TS_CYCLES
            if i % 400 == 399:
                t += 8 * TS_CYCLES  # 160 ms without frames: the controller's link watchdog fires
                outages += 1
            counts = 40 + int(rng.integers(0, 12))
            if i % 250 < 30:
                counts = 0        # the motor "stalls": the PI saturates at full duty
                sats += 1
            elif i % 97 == 13:
                counts = 0xFFFF   # encoder overflow
                sats += 1
            frame = bytearray(_sensor(i, counts=counts, echo=seq, hold=int(rng.integers(0, 256))))
            if rng.random() < 0.05:
                frame[int(rng.integers(0, len(frame)))] ^= 1 << int(rng.integers(0, 8))
                flips += 1
            if rng.random() < 0.03:
                frame = bytearray(rng.integers(0, 256, int(rng.integers(1, 4))).astype(np.uint8).tobytes()) + frame
                garbage += 1
            n = -(-(t - ovf0) // 16_384)
            end = ovf0 + n * 16_384 + 3_000  # right after a millis() step: the step reads the same ms
            _push_frame(chip, bytes(frame), end)
            chip.run_until(end)
            now = ms(millis_at)
            chip.run_until(end + 120_000)
            _, v = chip.take_tx()
            avr_tx += bytes(int(x) for x in v)
            got = tx.feed(v)
            if got:
                seq = got[-1]["seq"]
            _, lv = chip.take_log()
            avr_log += bytes(int(x) for x in lv)
            for m in range(prev_ms + 1, now):
                for chunk in host.step(m):
                    host_tx += chunk
            for chunk in host.step(now, bytes(frame)):
                host_tx += chunk
            prev_ms = now
            t = end
        for m in range(prev_ms + 1, ms(millis_at)):  # the AVR's loop ran on after the last frame (predictions)
            for chunk in host.step(m):
                host_tx += chunk
        assert chip.counters()["rx_overruns"] == 0 and chip.counters()["log_framing_errors"] == 0
    host_log = host.pop(0)
    host.close()
    assert outages >= 4 and flips > 60 and garbage > 30 and sats > 200
    assert len(avr_tx) > 0.9 * n_frames * PROTOCOL.message("control").frame_len
    if bytes(avr_tx) != bytes(host_tx):
        a, h = _ControlStream().feed(avr_tx), _ControlStream().feed(host_tx)
        i = next((i for i, (x, y) in enumerate(zip(a, h)) if x != y), min(len(a), len(h)))
        raise AssertionError(f"first difference at control frame {i}: avr {a[i - 2:i + 3]} host {h[i - 2:i + 3]}")
    # the log lines equal but for the node's own loop() time, which is the chip's (micros() of Timer0) on the AVR
    # and 0 on the host, whose clock stands still within a loop: those two columns are compared apart
    cols = log_fields(Role.CONTROLLER)
    t_col, o_col = cols.index("step_max_us"), cols.index("overruns")

    def split(text: bytes):
        same, times = [], []
        for ln in text.decode("ascii").splitlines():
            f = ln.split(",")
            if len(f) == len(cols) and not ln.startswith("#"):
                times.append((int(f[t_col]), int(f[o_col])))
                f[t_col] = f[o_col] = "-"
            same.append(",".join(f))
        return same, times

    (avr_same, avr_times), (host_same, host_times) = split(bytes(avr_log)), split(host_log)
    assert avr_same == host_same
    assert set(host_times) == {(0, 0)} and len(avr_times) == len(host_times) > 1000
    assert all(o == 0 for _, o in avr_times) and 108 <= max(t for t, _ in avr_times) <= 2000


def _portable_copy(proj, dest):
    """The generated project with -DWNCS_PORTABLE in its build flags: the portable C instead of the AVR layer."""
    import shutil

    shutil.copytree(proj, dest)
    ini = (dest / "platformio.ini").read_text()
    (dest / "platformio.ini").write_text(ini.replace("build_flags =", "build_flags =\n    -DWNCS_PORTABLE", 1))
    return dest


#: Timer0's overflow (millis()) every 64 x 256 cycles, and its vector on the ATmega328P
T0_OVF_CYCLES, T0_OVF_VECTOR = 16_384, 16


def _control_bytes(elf, harness, frames) -> bytes:
    """The controller's TX bytes for a list of sensor frames, one every 27 Timer0 overflows (27.6 ms).

    Every frame's last byte arrives 3,000 cycles after an overflow of Timer0, so the millis() the step reads
    (a few hundred cycles later in either build) is the same in two builds of different speed: a frame that
    ended next to an overflow would be stepped 1 ms apart, and the RTT estimate would differ by that ms.
    """
    out = bytearray()
    with AvrChip(elf, harness) as chip:
        chip.run_until(F_CPU // 10)
        ovf = chip.isr_stats()[T0_OVF_VECTOR][4]   # the last overflow so far
        t = ovf + 3_000
        for frame in frames:
            t += 27 * T0_OVF_CYCLES
            _push_frame(chip, frame, t)
            chip.run_until(t + 120_000)
            _, v = chip.take_tx()
            out += bytes(int(x) for x in v)
    return bytes(out)


def test_the_portable_build_on_the_chip_equals_the_avr_layer(ctrl_node, harness, tmp_path):
    """firmware/arch/avr/ gives the very integers of the portable C: the adaptive DFR controller built for the Uno
    with -DWNCS_PORTABLE (no AVR assembly: wncs_arch.h selects no layer) sends the same control frames as the AVR
    build over 600 sensor frames that saturate the PI (stalls), overflow the encoder and corrupt bytes. The two
    builds differ (the portable one has none of the AVR layer's code: no wncs_sat_note_keep, another size)."""
    from wncs.firmware.toolchain import build_avr_project

    proj, build = ctrl_node
    portable = build_avr_project(_portable_copy(proj, tmp_path / "portable"), tmp_path / "avr")
    assert portable.text != build.text
    assert not elf_labels(portable.elf, ("wncs_sat_note_keep",)) and elf_labels(build.elf, ("wncs_sat_note_keep",))
    rng = np.random.default_rng(11)
    frames = []
    for i in range(600):
        counts = 0 if i % 150 < 25 else (0xFFFF if i % 97 == 13 else 40 + int(rng.integers(0, 12)))
        f = bytearray(_sensor(i, counts=counts, echo=(i - 3) & 0xFF, hold=int(rng.integers(0, 256))))
        if rng.random() < 0.04:
            f[int(rng.integers(0, len(f)))] ^= 1 << int(rng.integers(0, 8))
        frames.append(bytes(f))
    a = _control_bytes(build.elf, harness, frames)
    b = _control_bytes(portable.elf, harness, frames)
    assert len(a) > 500 * PROTOCOL.message("control").frame_len
    assert a == b


def test_cli_hil_simavr_reports_the_chips_loop_time(run_cli):
    """wncs simulate --hil simavr says how long the real controller's loop() took on the chip (JSON and text);
    the host emulator, whose clock stands still within a loop, does not pretend to know."""
    import json

    res = run_cli("simulate", "--scenario", "pi-80", "--hil", "simavr", "--board", "uno", "--duration", "2", "--json")
    assert res.rc == 0, res.stderr
    out = json.loads(res.stdout)
    assert 108 <= out["controller_step_max_us"] <= 2000 and out["controller_overruns"] == 0
    res = run_cli("simulate", "--scenario", "pi-80", "--board", "uno", "--duration", "1", "--json")
    assert res.rc == 0 and "controller_step_max_us" not in json.loads(res.stdout)


def test_cli_hil_simavr_needs_the_uno(run_cli):
    """--hil simavr with another board: one line naming the fix, no traceback."""
    from conftest import assert_one_line_error

    res = run_cli("simulate", "--scenario", "pi-80", "--hil", "simavr", "--board", "due", "--duration", "1")
    assert_one_line_error(res, "--board uno")


# ---------------------------------------------------------------------------- hot path

#: libgcc helpers the controller's per-frame path must not reach: division, 32x32 multiplies, run-time shifts
FORBIDDEN = ("__udivmodsi4", "__divmodsi4", "__udivmodhi4", "__divmodhi4", "__udivmodqi4", "__divmodqi4",
             "__mulsi3", "__muldi3", "__muluhisi3", "__mulshisi3", "__ashlsi3", "__ashrsi3", "__lshrsi3")
#: The root of the hot path: the sketch's frame handler (templates/roles/controller.cpp.j2), kept out of line
#: so that it is a function of the ELF; everything a link byte and a sensor frame run is reached from it.
HOT_ROOT = "wncs_link_poll"
#: Not followed: the log (excluded from the step by the issue; its store is wncs_log_line, its printing Print
#: and SoftwareSerial, sent by log_pump outside the frame handler).
HOT_EXCLUDED = ("Print::", "SoftwareSerial::", "wncs_log_")

PLANTED = r"""
#include <stdint.h>
volatile uint32_t g32a = 123456789ul, g32b = 1234ul;
volatile int16_t g16a = -1234, g16b = 321;
volatile uint8_t gn = 5;
volatile int32_t out;
__attribute__((noinline)) void root_clean(void) {
  out = (int32_t)g16a * g16b;     /* 16x16->32: allowed */
  out = (int32_t)(g32a >> 13);    /* constant shifts (a counted loop with an ldi count at -Os): allowed */
  out = (int32_t)(g32a << 3);
}
__attribute__((noinline)) static void helper_div(void) { out = (int32_t)(g32a / g32b); }
__attribute__((noinline)) void root_div(void) { helper_div(); }            /* reached through a callee */
__attribute__((noinline)) void root_mul32(void) { out = (int32_t)g32a * (int32_t)g32b; }
__attribute__((noinline)) void root_shr(void) { out = (int32_t)(g32a >> gn); }
__attribute__((noinline)) void root_shl(void) { out = (int32_t)(g32a << gn); }
int main(void) { root_clean(); root_div(); root_mul32(); root_shr(); root_shl(); for (;;) {} }
"""


def test_hot_path_check_catches_each_planted_construct(tmp_path):
    """The call-graph check (tests/avr_hotpath.py) can fail: a small program built by avr-gcc -Os for the
    ATmega328P plants a division (behind a callee), a 32x32 multiply and run-time shifts right and left
    (avr-gcc's inline shift loops); each root is flagged with exactly its construct, the clean one with none."""
    import avr_hotpath as hp

    src, elf = tmp_path / "planted.c", tmp_path / "planted.elf"
    src.write_text(PLANTED)
    subprocess.run(["avr-gcc", "-mmcu=atmega328p", "-Os", "-o", str(elf), str(src)], check=True)
    kinds = {r: sorted({f.kind for f in hp.check(elf, r)[1]})
             for r in ("root_clean", "root_div", "root_mul32", "root_shr", "root_shl")}
    assert kinds == {"root_clean": [], "root_div": ["division"], "root_mul32": ["32x32 multiply"],
                     "root_shr": ["run-time shift"], "root_shl": ["run-time shift"]}
    assert "helper_div" in hp.check(elf, "root_div")[0]


@pytest.mark.parametrize("controller,delay_model", [("adaptive-smith", "dfr"), ("adaptive-smith", "pade"),
                                                    ("adaptive-smith", "exact"), ("smith", "exact"), ("pi", None)])
def test_controller_hot_path_has_no_division_no_32x32_multiply_no_shift_loop(design, harness, controller, delay_model):
    """On the ELF built for the board: from the frame handler (HOT_ROOT: parse every byte, RTT,
    predictor, PI, encode, send; the log left out) no division, no 32x32 multiply, no shift by a run-time
    count (helper or inline loop) and no indirect call is reachable (tests/avr_hotpath.py, which
    test_hot_path_check_catches_each_planted_construct shows can fail). Then, on simavr, 200 frames with
    tau changes, outages and saturation never enter a forbidden helper anywhere in the firmware."""
    import avr_hotpath as hp

    _, build = build_uno_node(design, "controller", controller, delay_model)
    funcs = hp.disassemble(build.elf)
    seen, found = hp.check(build.elf, HOT_ROOT, HOT_EXCLUDED, funcs)
    # the board layer's own link driver (templates/boards/uno_link_uart.h.j2): reads inline (their labels lie in
    # a reached function), each frame written by wncs_link_put_frame (wncs_link_put when the ring lacks room)
    assert hp.functions_with_label(funcs, "wncs_link_read_") & seen, "the check did not reach the link reads"
    assert {"wncs_link_put_frame(unsigned char const*, unsigned char)", "wncs_link_put(unsigned char)"} <= seen, \
        "the check did not reach the link writes"
    assert not found, "on the controller's per-frame path: " + "; ".join(map(str, found))
    # dynamic: the profiled frame steps never enter a forbidden helper
    flen = PROTOCOL.message("sensor").frame_len
    with AvrChip(build.elf, harness) as chip:
        mark_controller_step(chip)
        for h in FORBIDDEN:
            if h in chip.symbols:
                chip.trap(chip.symbols[h][0])
        chip.run_until(F_CPU // 10)
        seq, t, answered, predicted, tx = 0, F_CPU // 10, 0, 0, _ControlStream()
        for k in range(200):
            t += TS_CYCLES * (9 if k % 100 == 99 else 1)  # a gap of 8 samples: predicted, then late frames
            counts = 0xFFFF if k % 41 == 7 else (0 if k % 60 < 8 else 40 + k % 13)
            _push_frame(chip, _sensor(k, counts=counts, echo=seq if k % 3 else (seq - 1) & 0xFF,
                                      hold=(k * 7) % 256), t)
            chip.run_until(t + 150_000)
            _, v = chip.take_tx()
            for f in tx.feed(v):
                seq = f["seq"]
                answered += f["answer"] == (k & 0xFF)
                predicted += f["answer"] != (k & 0xFF)
        assert answered >= 180 and predicted >= 8     # the gaps' samples were predicted (the step ran too)
        assert chip.counters()["traps"] == 0, "a division or 32x32 helper ran inside a frame step"
        _, cyc = chip.take_profile()
        assert len(cyc) >= 200 * flen


MUL_DIFF = case_loop(["wncs_fixed.h"], r"""
    int16_t c = (int16_t)pgm_read_word(&CASES[i][0]), a = (int16_t)pgm_read_word(&CASES[i][1]);
    int16_t b = (int16_t)pgm_read_word(&CASES[i][2]);
    uint32_t r = (uint32_t)wncs_mul_diff(c, a, b), s = (uint32_t)wncs_mul(c, a);
    uint16_t q[9];
    uint32_t p = (uint32_t)wncs_mul_align(27689, a, 19u, 20u); /* kp e of the thesis PI: no saturation tests */
    q[0] = (uint16_t)wncs_sig_sat((int32_t)a + b); q[1] = (uint16_t)wncs_sig_sat((int32_t)a - b);
    q[2] = (uint16_t)wncs_sig_sat((int32_t)c * a); q[3] = (uint16_t)wncs_sig_add(a, b);
    q[4] = (uint16_t)wncs_sig_sub(a, b);
    q[5] = (uint16_t)wncs_acc_rshift_round((int32_t)c * a, 20u); q[6] = (uint16_t)wncs_acc_rshift_round((int32_t)c * a, 17u);
    q[7] = (uint16_t)wncs_acc_rshift_round((int32_t)a * 3 + b, 2u); q[8] = (uint16_t)wncs_acc_rshift_round((int32_t)a + b, 3u);
    put32(r); put32(s);
    for (uint8_t j = 0; j < 9u; j++) { put16(q[j]); }
    put32(p);
    {
      int32_t x = (int32_t)(((uint32_t)(uint16_t)c << 16) | (uint16_t)a), y = (int32_t)(((uint32_t)(uint16_t)b << 16) | (uint16_t)c);
      uint32_t u = (uint32_t)wncs_acc_add(x, y), w = (uint32_t)wncs_acc_sub(x, y);
      put32(u); put32(w);
    }
""", after="""
  {
    uint16_t n = wncs_sat_events_get(), m;
    wncs_sat_events = 0xFFFEu; /* the counter saturates too */
    (void)wncs_sig_sat((int32_t)40000 + (int32_t)(int16_t)n); (void)wncs_sig_sat(-40000);
    m = wncs_sat_events_get();
    put16(n); put16(m);
  }
""")


def test_wncs_mul_diff_and_mul_on_the_avr_are_the_exact_products(ctrl_node, harness, tmp_path):
    """The AVR layer's inline assembly (firmware/arch/avr/wncs_fixed_avr.h), on the simulated chip: wncs_mul_diff(c, a, b) = c (a - b) with the
    17-bit difference (the 3-term all-pass) and wncs_mul(c, a) = c a, exactly, for the extremes of int16
    (+-32767, -32768, 0, +-1, the carries between bytes) and random operands; and the AVR paths of the saturating
    narrowing (wncs_sig_sat's 16-bit range test) and of wncs_sig_add/sub (GCC's overflow builtins) give the exact
    value clamped to int16, on sums, differences and products across the boundaries, the rounding shifts by 1..7
    (no negations) and 17..23 (16-bit steps) round half away from zero, wncs_mul_align's unsaturated kp e (PI) is the exact product, and
    wncs_acc_add/sub's overflow-flag form clamps 32-bit sums and differences across the int32 boundaries, and each
    saturation counts one event through WNCS_SAT_NOTE's register-saving call (the counter capped); built with avr-gcc -Os
    against the generated runtime (a project's lib/wncs)."""
    proj, _ = ctrl_node
    edge = [-32768, -32767, -256, -255, -1, 0, 1, 255, 256, 32767]
    rng = np.random.default_rng(11)
    cases = [(c, a, b) for c in edge for a in edge for b in (-32768, -1, 0, 32767)]
    cases += [tuple(int(v) for v in rng.integers(-32768, 32768, 3)) for _ in range(200)]
    write_cases(tmp_path, "int16_t", cases)
    lib = proj / "lib" / "wncs"
    out = list(run_program(tmp_path, MUL_DIFF, len(cases) * 38 + 4, len(cases) * 38 * 12 * 16 + 100_000,
                           include_dirs=[lib], sources=[lib / "wncs_fixed.c", lib / "arch" / "avr" / "wncs_fixed_avr.c"], harness=harness))
    tail = np.frombuffer(bytes(out[-4:]), dtype="<u2")
    raw = np.frombuffer(bytes(out[:-4]), dtype=np.uint8).reshape(-1, 38)
    assert len(raw) == len(cases)
    got = raw[:, :8].copy().view("<i4").reshape(-1, 2)
    want = np.array([(c * (a - b), c * a) for c, a, b in cases], dtype=np.int64)
    assert np.array_equal(got.astype(np.int64), want)
    sat = lambda x: max(-32768, min(32767, x))  # noqa: E731  (wncs_sig_sat: the exact value clamped to int16)
    rnd = lambda x, n: (1 if x >= 0 else -1) * ((abs(x) + (1 << (n - 1))) >> n)  # noqa: E731  (half away from 0)
    got = raw[:, 8:26].copy().view("<i2").reshape(-1, 9)
    want = np.array([(sat(a + b), sat(a - b), sat(c * a), sat(a + b), sat(a - b), rnd(c * a, 20), rnd(c * a, 17),
                      rnd(3 * a + b, 2), rnd(a + b, 3)) for c, a, b in cases])
    assert np.array_equal(got.astype(np.int64), want)
    assert np.array_equal(raw[:, 26:30].copy().view("<i4").ravel().astype(np.int64),
                          np.array([27689 * a * 2 for c, a, b in cases]))
    # wncs_acc_add/sub (AVR: the V flag) on 32-bit operands across the int32 boundaries, clamped
    sat32 = lambda x: max(-2**31, min(2**31 - 1, x))  # noqa: E731
    word = lambda hi, lo: ((hi & 0xFFFF) << 16 | (lo & 0xFFFF)) - ((1 << 32) if hi < 0 else 0)  # noqa: E731
    xy = [(word(c, a), word(b, c)) for c, a, b in cases]
    got = raw[:, 30:].copy().view("<i4").reshape(-1, 2).astype(np.int64)
    assert np.array_equal(got, np.array([(sat32(x + y), sat32(x - y)) for x, y in xy]))
    # one saturation event per clamped result (WNCS_SAT_NOTE's register-saving call), the counter capped
    events = sum(int(x != sat(x)) for c, a, b in cases for x in (a + b, a - b, c * a, a + b, a - b))
    events += sum(int(v != sat32(v)) for x, y in xy for v in (x + y, x - y))
    assert events > 100 and tail.tolist() == [events, 0xFFFF]


def _steps_of(elf, harness, frames, proto, key=None):
    """Whole-step cycles (wncs.sim.simavr.mark_controller_step) of the controller ELF for ``frames`` sensor frames
    at the sample rate (counts varying, the echo following the control frames)."""
    from wncs.firmware.protocol import Parser

    flen = proto.message("sensor").frame_len
    radio = Parser(proto, auth=lambda m, f: 0)
    out = []
    with AvrChip(elf, harness) as chip:
        mark_controller_step(chip)
        chip.run_until(F_CPU // 10)
        seq = 0
        for k in range(frames):
            values = dict(sample=k & 0xFF, counts=40 + k % 9, echo=seq, hold_ms=5, status=0)
            if proto.tag:
                values.update(session=0x5EC5, index=k)
            frame = encode("sensor", proto, key=key, **values)
            end = F_CPU // 10 + k * TS_CYCLES + 50_000
            chip.push_rx(frame, [end - (flen - 1 - i) * BYTE_CYCLES for i in range(flen)])
            chip.run_until(end + 150_000)
            got = [m for m in radio.feed(bytes(int(x) for x in chip.take_tx()[1])) if m.name == "control"]
            radio._last.clear()
            if got:
                seq = got[-1]["seq"]
            out.append(int(chip.take_profile()[1].sum()))
    return np.array(out[10:])


def test_the_authenticated_link_costs_the_uno_controller_within_its_guard(design, ctrl_node, harness):
    """The same controller (adaptive Smith, DFR) and the same sensor frames with and without the authenticated link:
    each step checks one sensor frame's tag and tags one control frame, and parses and sends 16 more bytes.
    The cost per frame, half the difference of the mean steps, stays below its guard, 2,250 cycles, about
    6 % above what is measured (2,118; the budget, 3,000 a frame, is bench/bench_cycles.py's, which prints
    both steps)."""
    from wncs.firmware.protocol import PROTOCOL_AUTH
    from wncs.sim.nodebuild import EMULATION_KEY

    auth = copy.deepcopy(design)
    auth["link"]["auth"] = "chaskey12-32"
    plain = _steps_of(ctrl_node[1].elf, harness, 60, PROTOCOL)
    tagged = _steps_of(build_uno_node(auth, "controller", "adaptive-smith", "dfr")[1].elf, harness, 60, PROTOCOL_AUTH,
                       EMULATION_KEY)
    per_frame = (tagged.mean() - plain.mean()) / 2
    assert 1_000 < per_frame <= 2_250, f"{per_frame:.0f} cycles a frame (steps {plain.mean():.0f} -> {tagged.mean():.0f})"
