#!/usr/bin/env python3
"""Cycle cost of one controller step on the ATmega328P, measured in simavr.

Generates the Uno controller (adaptive Smith predictor, each delay model) for the thesis design,
replaces its sketch with a measuring one and runs it in simavr (16 MHz), timing with Timer1:

* the runtime calls of the controller's per-frame path one by one (parse a sensor frame, RTT
  estimator, Smith predictor, PI, encode the control frame; ``step`` is their sum), clk/1;
* ``node``: what the generated ``loop()`` runs per sensor frame less the serial ports and the log:
  ``wncs_ctrl_rx`` over the frame's bytes, ``wncs_ctrl_on_sensor``, ``wncs_ctrl_on_loop``
  (firmware/wncs_node.c), clk/1;
* ``log``: the generated log line printed to the SoftwareSerial log (bit-banged, blocking), clk/64.

Prints cycles and microseconds per part (min / mean / max over 200 steps, 20 for the log).

    python bench/bench_cycles.py
"""

import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import goldens as golden  # noqa: E402  (the golden tool lives with the tests)
from wncs.firmware.codegen import GenOptions, generate
from wncs.firmware.toolchain import build_avr_project

SKETCH = r"""
#include <Arduino.h>
#include <avr/sleep.h>
#include "wncs_board.h"
#include "wncs_design.h"
#include "wncs_protocol.h"
#include "wncs_node.h"

static wncs_parser_t parser; static wncs_pi_t pi; static wncs_rtt_t rtt; static wncs_smith_t smith;
static wncs_ctrl_t node; static wncs_smith_t node_smith;
#define NPARTS 8
static uint32_t acc[NPARTS]; static uint16_t mn[NPARTS], mx[NPARTS];
static const char *names[NPARTS] = {"parse", "rtt", "smith", "pi", "encode", "step", "node", "log"};

static uint32_t log_acc = 0, log_mn = 0xFFFFFFFFul, log_mx = 0;  /* cycles, 64-cycle resolution */

static inline void note(uint8_t i, uint16_t c) { acc[i] += c; if (c < mn[i]) mn[i] = c; if (c > mx[i]) mx[i] = c; }

void setup() {
  Serial.begin(115200);
  WNCS_LOG.begin(WNCS_LOG_BAUD); WNCS_LOG.stopListening();
  wncs_parser_init(&parser); wncs_pi_init(&pi, &wncs_pi_cfg); wncs_rtt_init(&rtt, WNCS_TS_MS, WNCS_RTT_MAX_MS);
  wncs_smith_init(&smith, &wncs_smith_cfg);
  wncs_ctrl_init(&node, &wncs_node_cfg, &node_smith, 0);
  for (uint8_t i = 0; i < NPARTS; i++) { acc[i] = 0; mn[i] = 0xFFFF; mx[i] = 0; }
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
    wncs_smith_set_tau(&smith, (uint16_t)(200u + (k % 50u) * 4u));
    wncs_sig_t y = wncs_speed_from_counts(&wncs_node_cfg, parser.msg.sensor.counts);
    wncs_sig_t fb = wncs_smith_feedback(&smith, y);
    t3 = TCNT1;
    int16_t duty = wncs_pi_step(&pi, wncs_profile_sig[0], fb);
    t4 = TCNT1;
    wncs_control_t c; c.seq = (uint8_t)(k + 1); c.duty = wncs_duty_q12(&wncs_node_cfg, duty);
    (void)wncs_encode_control(&c, out); wncs_rtt_on_send(&rtt, c.seq, now); wncs_smith_sent(&smith, duty);
    t5 = TCNT1;
    /* the node: what the generated loop() runs per sensor frame, less the serial ports and the log */
    wncs_ctrl_out_t o;
    for (uint8_t i = 0; i < n; i++) {
      if (wncs_ctrl_rx(&node, frame[i])) wncs_ctrl_on_sensor(&node, &wncs_node_cfg, &node.parser.msg.sensor, now, &o);
    }
    (void)wncs_ctrl_on_loop(&node, &wncs_node_cfg, now);
    t6 = TCNT1;
    interrupts();
    (void)type; (void)tau;
    note(0, t1 - t0); note(1, t2 - t1); note(2, t3 - t2); note(3, t4 - t3); note(4, t5 - t4); note(5, t5 - t0);
    note(6, t6 - t5);
    if (k < 20) {
      /* the generated log line on the SoftwareSerial log (blocking bit-banged TX); Timer1 at clk/64 */
      TCCR1B = _BV(CS11) | _BV(CS10);
      uint16_t l0 = TCNT1;
      WNCS_LOG.print(now); WNCS_LOG.print(',');
      WNCS_LOG.print(o.sample); WNCS_LOG.print(',');
      WNCS_LOG.print(wncs_crps(&wncs_node_cfg, o.r)); WNCS_LOG.print(',');
      WNCS_LOG.print(wncs_crps(&wncs_node_cfg, o.y)); WNCS_LOG.print(',');
      WNCS_LOG.print(o.duty); WNCS_LOG.print(',');
      WNCS_LOG.print(o.tau_ms); WNCS_LOG.print(',');
      WNCS_LOG.println(wncs_crps(&wncs_node_cfg, o.y_fb));
      uint16_t l1 = TCNT1;
      TCCR1B = _BV(CS10);
      uint32_t lc = (uint32_t)(uint16_t)(l1 - l0) * 64u;
      log_acc += lc; if (lc < log_mn) log_mn = lc; if (lc > log_mx) log_mx = lc;
    }
  }
  for (uint8_t i = 0; i < NPARTS - 1u; i++) {
    Serial.print("cycles "); Serial.print(names[i]); Serial.print(' ');
    Serial.print(mn[i]); Serial.print(' '); Serial.print(acc[i] / 200u); Serial.print(' '); Serial.println(mx[i]);
  }
  Serial.print("cycles log "); Serial.print(log_mn); Serial.print(' '); Serial.print(log_acc / 20u); Serial.print(' ');
  Serial.println(log_mx);
  Serial.println("done"); Serial.flush();
  cli(); sleep_enable(); sleep_cpu();
}
void loop() {}
"""


def measure(delay_model: str, tmp: Path) -> dict:
    proj = tmp / f"uno-{delay_model}"
    generate(golden.thesis_design(), GenOptions(board="uno", role="controller", controller="adaptive-smith",
                                                delay_model=delay_model), proj)
    (proj / "src" / "main.cpp").write_text(SKETCH)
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


def main() -> int:
    if not shutil.which("simavr"):
        print("simavr is not installed (scripts/setup.sh installs it)")
        return 1
    with tempfile.TemporaryDirectory() as tmp:
        for dm in ("dfr", "pade", "exact"):
            res = measure(dm, Path(tmp))
            print(f"ATmega328P @ 16 MHz, controller step, adaptive Smith predictor ({dm}), cycles min/mean/max (us mean):")
            for name, (lo, mean, hi) in res.items():
                print(f"  {name:7s} {lo:6d} {mean:6d} {hi:6d}   ({mean / 16:.1f} us)")
            node, log = res["node"][1], res["log"][1]
            print(f"  -> node step {node / 16 / 20000 * 100:.2f} % of the 20 ms sample period, "
                  f"{(node + log) / 16 / 20000 * 100:.1f} % with the SoftwareSerial log line "
                  "(the serial ports' reads and writes in loop() come on top)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
