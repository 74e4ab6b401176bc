#!/usr/bin/env python3
"""Cycle cost of one controller step on the ATmega328P, measured in simavr.

First the real generated sketch (built exactly as for the board) runs in the wncs simavr harness
(wncs.sim.simavr): 300 sensor frames arrive over the link at the sample rate and the harness's
profiler sums the main-context cycles of each frame from the first link read (the board layer's
driver's wncs_link_read_N label) to the log
(parse, RTT, predictor, PI, encode, send; interrupts and the log excluded), for the adaptive Smith
predictor with each delay model and for the plain PI, and with the authenticated link (each frame's
Chaskey-12 tag checked or made) against the same controller without it. A second pass over the same frames measures the
control law (RTT + Smith predictor + PI) directly: the profiler runs only between the zero-cost
WNCS_LAW_MARK labels around the control law's calls in the runtime's controller step (wncs_node.c);
the board's .text is checked byte-identical to a build without the labels, and to the -g build whose
DWARF line table splits the law's cycles by source file.

Then, for the breakdown, the measuring sketch below on the same generated runtime: it runs the very
runtime calls of the controller's per-frame path (parse a sensor frame, RTT estimator, Smith
predictor, PI, encode the control frame) on synthetic inputs (the delay changing every frame), timing
each with Timer1 at clk/1, and an Arduino PID_v1-style float PI Compute() on the same chip; for each
delay model and for the plain PI. Prints cycles and microseconds per part and per step (min / mean /
max over 200 steps).

    python bench/bench_cycles.py
"""

import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import goldens as golden  # noqa: E402  (the golden tool lives with the tests)
from wncs.firmware.project import generate
from wncs.firmware.request import GenOptions
from wncs.firmware.toolchain import build_avr_project

SKETCH = r"""
#include <Arduino.h>
#include <avr/sleep.h>
#include "wncs_design.h"
#include "wncs_protocol.h"
#include "wncs_pi.h"
#include "wncs_rtt.h"
#include "wncs_smith.h"

static wncs_parser_t parser; static wncs_pi_t pi; static wncs_rtt_t rtt;
#if BENCH_SMITH
static wncs_smith_t smith;
#endif
static uint32_t acc[7]; static uint16_t mn[7], mx[7];
static const char *names[7] = {"parse", "rtt", "smith", "pi", "encode", "step", "pid_v1"};

/* Arduino PID_v1's Compute() (P_ON_E, DIRECT), written here for the comparison: float PI with the
   integral clamped to the output limits, as the library does (no D term used: kd = 0). */
static float pid_kp = 0.5f, pid_ki = 2.0f * 0.02f, pid_kd = 0.0f, pid_out_min = 0.0f, pid_out_max = 255.0f;
static float pid_sum = 0.0f, pid_last_in = 0.0f;
static volatile float pid_in, pid_set, pid_out;
static void pid_compute(void) {
  float input = pid_in, error = pid_set - input, d_input = input - pid_last_in;
  pid_sum += pid_ki * error;
  if (pid_sum > pid_out_max) pid_sum = pid_out_max; else if (pid_sum < pid_out_min) pid_sum = pid_out_min;
  float output = pid_kp * error + pid_sum - pid_kd * d_input;
  if (output > pid_out_max) output = pid_out_max; else if (output < pid_out_min) output = pid_out_min;
  pid_out = output;
  pid_last_in = input;
}

static inline void note(uint8_t i, uint16_t c) { acc[i] += c; if (c < mn[i]) mn[i] = c; if (c > mx[i]) mx[i] = c; }

void setup() {
  Serial.begin(115200);
  wncs_parser_init(&parser); wncs_pi_init(&pi, &wncs_pi_cfg); wncs_rtt_init(&rtt, WNCS_TS_MS, WNCS_RTT_MAX_MS);
#if BENCH_SMITH
  wncs_smith_init(&smith, &wncs_smith_cfg);
#endif
  for (uint8_t i = 0; i < 7; i++) { acc[i] = 0; mn[i] = 0xFFFF; mx[i] = 0; }
  TCCR1A = 0; TCCR1B = _BV(CS10); /* Timer1 at clk/1: one count per cycle */
  uint8_t frame[WNCS_SENSOR_FRAME_LEN], out[WNCS_CONTROL_FRAME_LEN];
  for (uint16_t k = 0; k < 200; k++) {
    wncs_sensor_t m; m.sample = (uint8_t)k; m.counts = (uint16_t)(40 + (k % 7)); m.echo = (uint8_t)(k > 12 ? k - 12 : 0);
    m.hold_ms = 5; m.status = 0;
    uint8_t n = wncs_encode_sensor(&m, frame);
    uint32_t now = 20ul * k + 3ul;
    noInterrupts();
    uint16_t t0 = TCNT1, t1, t2, t3, t4, t5, t6;
    uint8_t type = 0;
    for (uint8_t i = 0; i < n; i++) type = wncs_parser_feed(&parser, frame[i]);
    t1 = TCNT1;
    wncs_rtt_on_recv(&rtt, parser.msg.sensor.echo, now, parser.msg.sensor.hold_ms);
    uint16_t tau = wncs_rtt_sample(&rtt, now);
    t2 = TCNT1;
    wncs_sig_t y = wncs_speed_from_counts(&wncs_node_cfg, parser.msg.sensor.counts);
#if BENCH_SMITH
    wncs_smith_set_tau(&smith, (uint16_t)(200u + (k % 50u) * 4u));
    wncs_sig_t fb = wncs_smith_feedback(&smith, y);
#else
    wncs_sig_t fb = y;
#endif
    t3 = TCNT1;
    int16_t duty = wncs_pi_step(&pi, wncs_profile_sig[0], fb);
    t4 = TCNT1;
    wncs_control_t c; c.seq = (uint8_t)(k + 1); c.duty = wncs_duty_q12(&wncs_node_cfg, duty);
    (void)wncs_encode_control(&c, out); wncs_rtt_on_send(&rtt, c.seq, now);
#if BENCH_SMITH
    wncs_smith_sent(&smith, duty);
#endif
    t5 = TCNT1;
    interrupts();
    (void)type; (void)tau; t6 = t5;
    note(0, t1 - t0); note(1, t2 - t1); note(2, t3 - t2); note(3, t4 - t3); note(4, t5 - t4); note(5, t6 - t0);
    pid_in = (float)(40 + (k % 7)) * 2.5f; pid_set = 100.0f;
    noInterrupts();
    uint16_t p0 = TCNT1;
    pid_compute();
    uint16_t p1 = TCNT1;
    interrupts();
    note(6, p1 - p0);
  }
  for (uint8_t i = 0; i < 7; i++) {
    Serial.print("cycles "); Serial.print(names[i]); Serial.print(' ');
    Serial.print(mn[i]); Serial.print(' '); Serial.print(acc[i] / 200u); Serial.print(' '); Serial.println(mx[i]);
  }
  Serial.println("done"); Serial.flush();
  cli(); sleep_enable(); sleep_cpu();
}
void loop() {}
"""


def measure(delay_model: str | None, tmp: Path) -> dict:
    """The measuring sketch on the generated Uno controller (adaptive Smith predictor with delay_model, or the
    plain PI for None): cycles per part and per step, and PID_v1's Compute()."""
    proj = tmp / f"uno-{delay_model or 'pi'}"
    generate(golden.thesis_design(), GenOptions(board="uno", role="controller",
                                                controller="adaptive-smith" if delay_model else "pi",
                                                delay_model=delay_model), proj)
    (proj / "src" / "main.cpp").write_text(f"#define BENCH_SMITH {1 if delay_model else 0}\n" + SKETCH)
    build = build_avr_project(proj, tmp / "build")
    run = subprocess.run(["simavr", "-m", "atmega328p", "-f", "16000000", str(build.elf)],
                         capture_output=True, text=True, timeout=120)
    out = run.stdout + run.stderr  # simavr echoes the UART on stderr
    res = {}
    for name, lo, mean, hi in re.findall(r"cycles (\w+) (\d+) (\d+) (\d+)", out):
        res[name] = (int(lo), int(mean), int(hi))
    if "step" not in res:
        raise SystemExit(f"simavr gave no measurement:\n{out[-2000:]}")
    return res


def _line_files(elf: Path, addrs) -> dict[int, str]:
    """Byte address -> source file name of the instruction (DWARF line table, avr-addr2line)."""
    addrs = list(addrs)
    out = subprocess.run(["avr-addr2line", "-e", str(elf)] + [hex(a) for a in addrs],
                         capture_output=True, text=True, check=True).stdout.splitlines()
    return {a: line.split(":")[0].split("/")[-1] for a, line in zip(addrs, out)}


def _text(elf: Path) -> bytes:
    from wncs.firmware.toolchain import elf_image

    return elf_image(elf)


def _build_without_law_marks(proj: Path, build_dir: Path):
    """The same project built with ``-DWNCS_NO_LAW_MARKS`` (WNCS_LAW_MARK empty: no labels)."""
    copy = build_dir / f"{proj.name}-no-law-marks"
    if copy.exists():
        shutil.rmtree(copy)
    shutil.copytree(proj, copy)
    ini = copy / "platformio.ini"
    text = ini.read_text()
    if "build_flags =" not in text:
        raise SystemExit(f"{ini}: no build_flags line to add -DWNCS_NO_LAW_MARKS to")
    ini.write_text(text.replace("build_flags =", "build_flags = -DWNCS_NO_LAW_MARKS", 1))
    return build_avr_project(copy, build_dir)


def _drive(elf: Path, mark, frames: int, skip: int, auth: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Feed ``frames`` sensor frames at the sample rate to the controller ELF in simavr with the profiler's
    marks set by ``mark(chip)``; (profiled cycles per frame from frame ``skip`` on, per-instruction histogram
    of those frames). The same inputs for every call: the runs are deterministic. ``auth``: the frames of the
    authenticated link (protocol v3, tagged with the emulation key the ELF was built with)."""
    from wncs.firmware.protocol import PROTOCOL, PROTOCOL_AUTH, decode
    from wncs.firmware.protocol import encode as encode_frame
    from wncs.sim.nodebuild import EMULATION_KEY
    from wncs.sim.simavr import F_CPU, AvrChip

    proto = PROTOCOL_AUTH if auth else PROTOCOL

    def encode(name, index, **values):
        if auth:  # one session, the frame's 32-bit index: k
            return encode_frame(name, proto, key=EMULATION_KEY, session=0x5EC5, index=index, **values)
        return encode_frame(name, proto, **values)

    flen = proto.message("sensor").frame_len
    clen = proto.message("control").frame_len
    steps = []
    with AvrChip(elf) as chip:
        mark(chip)
        chip.run_until(F_CPU // 10)
        seq = 0
        for k in range(frames):
            if k == skip:
                chip.histogram(start=True)
            frame = encode("sensor", k, sample=k & 0xFF, counts=40 + k % 7, echo=seq, hold_ms=5, status=0)
            end = F_CPU // 10 + k * 320_000 + 50_000
            chip.push_rx(frame, [end - (flen - 1 - i) * 1389 for i in range(flen)])
            chip.run_until(end + 150_000)
            _, v = chip.take_tx()
            if len(v) >= clen:
                seq = decode(bytes(int(x) for x in v[-clen:]), proto)["seq"]
            _, cyc = chip.take_profile()
            steps.append(int(cyc.sum()))
        hist = chip.instruction_cycles()
    return np.array(steps[skip:]), hist


def measure_real_sketch(controller: str, delay_model: str | None, frames: int = 300, auth: bool = False) -> dict:
    """Whole step and control law per frame (cycles) of the generated controller, as built for the board, in
    simavr.

    Two passes over the same 300 frames: the whole step (wncs.sim.simavr.mark_controller_step, first link
    read to the log) and the control law alone (wncs.sim.simavr.mark_control_law: the WNCS_LAW_MARK labels
    around the RTT estimator's, the Smith predictor's and the PI's calls in wncs_node.c, call overheads
    included). The labels emit no instruction: the board's ``.text`` is checked byte-identical to a build
    without them (``-DWNCS_NO_LAW_MARKS``). Both passes run a second build with DWARF line information
    (``-g``), also checked byte-identical, whose line table splits the law's cycles by source file
    (``law_files``: what the marks enclose besides the law's own code, e.g. the node's argument moves).
    ``auth``: the design with the authenticated link (every sensor frame's tag checked, every control
    frame tagged).
    """
    from wncs.sim.simavr import build_uno_node, mark_control_law, mark_controller_step

    design = golden.auth_design() if auth else golden.thesis_design()
    proj, build = build_uno_node(design, "controller", controller, delay_model)
    work = Path(tempfile.gettempdir()) / "wncs-bench-cycles-debug"
    dbg = build_avr_project(proj, work, debug=True)
    board = _text(build.elf)
    if _text(dbg.elf) != board:
        raise SystemExit("the -g build differs from the board's build: no line-table breakdown")
    if _text(_build_without_law_marks(proj, work).elf) != board:
        raise SystemExit("the WNCS_LAW_MARK labels changed the board's code (.text differs from the build "
                         "with -DWNCS_NO_LAW_MARKS): move them (firmware/wncs_fixed.h)")
    skip = 10  # from the 11th frame: the estimator has measured
    steps, _ = _drive(dbg.elf, mark_controller_step, frames, skip, auth)
    law, hist = _drive(dbg.elf, mark_control_law, frames, skip, auth)
    words = np.flatnonzero(hist)
    files = _line_files(dbg.elf, (int(w) * 2 for w in words))
    by_file: dict[str, float] = {}
    for w in words:
        f = files[int(w) * 2]
        by_file[f] = by_file.get(f, 0.0) + float(hist[w]) / len(law)
    return {"step": steps, "law": law, "law_files": dict(sorted(by_file.items(), key=lambda kv: -kv[1])),
            "text_bytes": len(board)}


def main() -> int:
    if not shutil.which("simavr"):
        print("simavr is not installed (scripts/setup.sh installs it)")
        return 1
    from wncs.sim.simavr import simavr_available

    if simavr_available():
        for ctl, dm in (("adaptive-smith", "dfr"), ("adaptive-smith", "pade"), ("adaptive-smith", "exact"),
                        ("pi", None)):
            r = measure_real_sketch(ctl, dm)
            st, law = r["step"], r["law"]
            name = f"{ctl}, {dm}" if dm else ctl
            print(f"ATmega328P, generated controller sketch as built for the Uno ({name}), simavr harness: whole step "
                  f"(parse .. send, log and interrupts excluded) min/mean/max {st.min()} / {st.mean():.0f} / {st.max()} "
                  f"cycles ({st.mean() / 16:.0f} us mean); budget <= 2,500 mean / 3,000 max")
            split = ", ".join(f"{f} {c:.0f}" for f, c in r["law_files"].items() if c >= 0.5)
            print(f"  control law (RTT + {'Smith predictor + ' if dm else ''}PI), measured between its WNCS_LAW_MARK "
                  f"labels (call overheads included): min/mean/max {law.min()} / {law.mean():.0f} / {law.max()} "
                  f"cycles; budget <= 800; by source line: {split}")
        # the authenticated link: the same controller, each sensor frame's tag checked and each control frame
        # tagged (two Chaskey-12 tags per step: one per frame)
        for ctl, dm in (("adaptive-smith", "dfr"), ("pi", None)):
            plain, auth = measure_real_sketch(ctl, dm), measure_real_sketch(ctl, dm, auth=True)
            a, b = plain["step"], auth["step"]
            name = f"{ctl}, {dm}" if dm else ctl
            print(f"ATmega328P, authenticated link (Chaskey-12, 32-bit tags), generated controller ({name}): whole step "
                  f"min/mean/max {b.min()} / {b.mean():.0f} / {b.max()} cycles against {a.min()} / {a.mean():.0f} / "
                  f"{a.max()} without; the tags cost {b.mean() - a.mean():.0f} cycles a step, "
                  f"{(b.mean() - a.mean()) / 2:.0f} a frame (budget <= 3,000 a frame); flash {auth['text_bytes']} "
                  f"bytes against {plain['text_bytes']}")
    else:
        print("libsimavr-dev missing: the real-sketch measurement is skipped (scripts/setup.sh installs it)")
    with tempfile.TemporaryDirectory() as tmp:
        for dm in ("dfr", "pade", "exact", None):
            res = measure(dm, Path(tmp))
            what = f"adaptive Smith predictor ({dm})" if dm else "plain PI (no predictor)"
            print(f"ATmega328P @ 16 MHz, measuring sketch, controller step, {what}, cycles min/mean/max (us mean)"
                  f" (the parts timed with Timer1; pid_v1 = Arduino PID_v1 Compute(), float PI, same chip):")
            for name, (lo, mean, hi) in res.items():
                print(f"  {name:7s} {lo:6d} {mean:6d} {hi:6d}   ({mean / 16:.1f} us)")
            print(f"  -> {res['step'][1] / 16 / 20000 * 100:.2f} % of the 20 ms sample period")
    return 0


if __name__ == "__main__":
    sys.exit(main())
