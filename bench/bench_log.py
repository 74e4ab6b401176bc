#!/usr/bin/env python3
"""Cycle cost of the controller's log on the ATmega328P, measured in simavr.

The Uno controller's log goes to a TX-only SoftwareSerial. The generated controller now only
stores the line's seven integers in the per-frame step (wncs_log_line) and loop() sends one
character per pass in the link's quiet time (wncs_log_next + SoftwareSerial::write). This script
builds the Uno controller (adaptive Smith, DFR) with a measuring sketch that times, with Timer1
at clk/1 in simavr (16 MHz):

  line   wncs_log_line of a controller line (what the per-frame step adds to on_sensor)
  next   one wncs_log_next call (the formatting part of a loop() pass; max = a field's formatting)
  write  one SoftwareSerial::write at the log baud (the blocking part of a loop() pass)
  print  the old way: the seven WNCS_LOG.print calls of one line (what on_sensor used to block)

Add the ``line`` figure to bench_cycles.py's ``step`` for the worst-case on_sensor with the log.

    python bench/bench_log.py
"""

import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import goldens as golden  # noqa: E402  (the golden tool lives with the tests)
from wncs.firmware.project import generate
from wncs.firmware.request import GenOptions
from wncs.firmware.toolchain import build_avr_project

SKETCH = r"""
#include <Arduino.h>
#include <avr/sleep.h>
#include "wncs_board.h"
#include "wncs_design.h"
#include "wncs_log.h"

static wncs_log_t wlog;
static uint32_t acc[4]; static uint16_t mn[4], mx[4], cnt[4];
static const char *names[4] = {"line", "next", "write", "print"};
static inline void note(uint8_t i, uint16_t c) { acc[i] += c; cnt[i]++; if (c < mn[i]) mn[i] = c; if (c > mx[i]) mx[i] = c; }

void setup() {
  Serial.begin(115200);
  WNCS_LOG.begin(WNCS_LOG_BAUD);
  wncs_log_init(&wlog);
  for (uint8_t i = 0; i < 4; i++) { acc[i] = 0; mn[i] = 0xFFFF; mx[i] = 0; cnt[i] = 0; }
  TCCR1A = 0; TCCR1B = _BV(CS10); /* Timer1 at clk/1 */
  for (uint16_t k = 0; k < 100; k++) {
    int32_t v[7];
    v[0] = 3600000L + 20L * k; v[1] = (uint8_t)k; v[2] = 15000; v[3] = -(int32_t)k * 37; v[4] = 255; v[5] = 400;
    v[6] = 12345;
    uint16_t t0 = TCNT1;
    (void)wncs_log_line(&wlog, 0, v, 7u);
    uint16_t t1 = TCNT1;
    note(0, t1 - t0);
    for (;;) {
      uint16_t a = TCNT1;
      int ch = wncs_log_next(&wlog);
      uint16_t b = TCNT1;
      if (ch < 0) break;
      note(1, b - a);
      a = TCNT1;
      WNCS_LOG.write((uint8_t)ch);
      b = TCNT1;
      note(2, b - a);
    }
    uint16_t p0 = TCNT1;
    WNCS_LOG.print(v[0]); WNCS_LOG.print(','); WNCS_LOG.print(v[1]); WNCS_LOG.print(',');
    WNCS_LOG.print(v[2]); WNCS_LOG.print(','); WNCS_LOG.print(v[3]); WNCS_LOG.print(',');
    WNCS_LOG.print(v[4]); WNCS_LOG.print(','); WNCS_LOG.print(v[5]); WNCS_LOG.print(',');
    WNCS_LOG.println(v[6]);
    uint16_t p1 = TCNT1;
    note(3, p1 - p0); /* < 65536 cycles = 4.1 ms; longer lines wrap: see the byte count */
  }
  for (uint8_t i = 0; i < 4; i++) {
    Serial.print("cycles "); Serial.print(names[i]); Serial.print(' ');
    Serial.print(mn[i]); Serial.print(' '); Serial.print(acc[i] / cnt[i]); Serial.print(' '); Serial.println(mx[i]);
  }
  Serial.println("done"); Serial.flush();
  cli(); sleep_enable(); sleep_cpu();
}
void loop() {}
"""


def main() -> int:
    if not shutil.which("simavr"):
        print("simavr is not installed (scripts/setup.sh installs it)")
        return 1
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        proj = tmp / "uno-ctrl"
        generate(golden.thesis_design(), GenOptions(board="uno", role="controller", controller="adaptive-smith",
                                                    delay_model="dfr"), proj)
        (proj / "src" / "main.cpp").write_text(SKETCH)
        build = build_avr_project(proj, tmp / "build")
        run = subprocess.run(["simavr", "-m", "atmega328p", "-f", "16000000", str(build.elf)],
                             capture_output=True, text=True, timeout=300)
        out = run.stdout + run.stderr
        res = {n: (int(a), int(b), int(c)) for n, a, b, c in re.findall(r"cycles (\w+) (\d+) (\d+) (\d+)", out)}
        if "line" not in res:
            print(f"simavr gave no measurement:\n{out[-2000:]}")
            return 1
    print("ATmega328P @ 16 MHz, controller log (SoftwareSerial TX at the board's log baud), cycles min/mean/max:")
    for name, (lo, mean, hi) in res.items():
        print(f"  {name:6s} {lo:6d} {mean:6d} {hi:6d}   (max {hi / 16:.1f} us)")
    print(f"  -> the per-frame step now adds {res['line'][2] / 16:.1f} us; the old prints blocked it for "
          f"{res['print'][1] / 16:.0f} us on average (the 16-bit timer wraps above 4.1 ms, so their max is a lower "
          f"bound); a loop() pass sends one character: <= {(res['next'][2] + res['write'][2]) / 16:.0f} us")
    return 0


if __name__ == "__main__":
    sys.exit(main())
