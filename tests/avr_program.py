"""Small AVR test programs on simavr's ATmega328P: a C ``main`` that writes its results over USART0.

A test tool (like ``goldens.py`` and ``avr_hotpath.py``), used by ``tests/firmware/test_fixed_avr.py``,
``tests/firmware/test_smith_avr.py``, ``tests/sim/test_simavr.py`` (the fixed-point products) and ``tests/firmware/test_protocol.py``
(the AVR CRC). A test writes its program as :func:`case_loop` (the C it runs for each case of ``cases.h``)
or as :data:`PRELUDE` + its own ``main`` (which calls ``uart_init()`` first, then ``put``/``put16``/``put32``),
its cases as a flash table (:func:`write_cases`, read with ``pgm_read_*``), and :func:`run_program` builds
it with ``avr-gcc -mmcu=atmega328p -Os`` against the given include folders and runs it until the expected
number of output bytes has come, or fails with one line when the cycle limit is reached first.
:data:`NEEDS_CHIP` is the tests' skip mark where avr-gcc or the simavr harness is missing.

The USART runs at U2X with UBRR = 1: F_CPU / (8 (UBRR + 1)) = 1 Mbaud, 8N1, so one byte takes
:data:`BYTE_CYCLES` = 10 * 8 (UBRR + 1) = 160 cycles and ``put`` cannot write faster than that. The harness
keeps at most :data:`TX_KEEP` TX bytes between two ``take_tx()`` calls (firmware/simavr/wncs_simavr.c's
queue, 2^13 - 1 entries, further bytes are dropped): the run takes them in steps of :data:`STEP_BYTES` byte
times, half of that.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from wncs.firmware.toolchain import toolchain_available
from wncs.sim.simavr import AvrChip, simavr_available

__all__ = ["UBRR", "BYTE_CYCLES", "TX_KEEP", "STEP_BYTES", "PRELUDE", "NEEDS_CHIP", "C_INT_TYPES", "c_literal",
           "cases_header", "write_cases", "case_loop", "build", "run_elf", "run_program"]

#: USART0's baud register in the prelude (with U2X0: F_CPU / (8 (UBRR + 1)) baud).
UBRR = 1
#: Cycles of one 8N1 byte (10 bit times of 8 (UBRR + 1) cycles each).
BYTE_CYCLES = 10 * 8 * (UBRR + 1)
#: TX bytes the harness keeps between two take_tx() calls (its queue of 2^13 entries, one slot free).
TX_KEEP = 2**13 - 1
#: Byte times per run step (half the harness's TX queue: a step can never overflow it).
STEP_BYTES = TX_KEEP // 2

#: The shared C prelude: the headers, USART0 set-up (transmit only) and little-endian writers.
PRELUDE = r"""
#include <avr/io.h>
#include <avr/pgmspace.h>
static inline void uart_init(void)
{
  UCSR0A = _BV(U2X0); UBRR0H = 0; UBRR0L = %du; UCSR0B = _BV(TXEN0); UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
}
static inline void put(uint8_t b) { while (!(UCSR0A & _BV(UDRE0))) { } UDR0 = b; }
static inline void put16(uint16_t v) { put((uint8_t)v); put((uint8_t)(v >> 8)); }
static inline void put32(uint32_t v) { put16((uint16_t)v); put16((uint16_t)(v >> 16)); }
""" % UBRR

#: A test's skip mark: the programs need avr-gcc (with avr-libc) and the simavr harness.
NEEDS_CHIP = pytest.mark.skipif(not (simavr_available() and toolchain_available("avr-gcc")),
                                reason="needs libsimavr-dev, libelf-dev, pkg-config and avr-gcc (scripts/setup.sh)")

#: C integer type -> (bits, signed, literal suffix) on the AVR (int is 16 bits: 32-bit literals need L).
C_INT_TYPES = {
    "int8_t": (8, True, ""), "uint8_t": (8, False, "u"),
    "int16_t": (16, True, ""), "uint16_t": (16, False, "u"),
    "int32_t": (32, True, "L"), "uint32_t": (32, False, "UL"),
}


def c_literal(value: int, ctype: str) -> str:
    """``value`` as a C constant of ``ctype`` (a type of :data:`C_INT_TYPES`), checked to fit it.

    The signed minimum is written ``(-MAX - 1)`` (``-32768`` would be the negation of an int too wide for
    int16, and on the AVR ``-2147483648`` a negated unsigned long)."""
    if ctype not in C_INT_TYPES:
        raise ValueError(f"{ctype!r} is not one of {sorted(C_INT_TYPES)}")
    bits, signed, suffix = C_INT_TYPES[ctype]
    lo, hi = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if signed else (0, (1 << bits) - 1)
    value = int(value)
    if not lo <= value <= hi:
        raise ValueError(f"{value} does not fit {ctype} ({lo}..{hi})")
    if signed and value == lo:
        return f"(-{hi}{suffix} - 1)"
    return f"{value}{suffix}"


def cases_header(ctype, rows) -> str:
    """The text of ``cases.h``: ``N_CASES`` and the flash table ``CASES`` of ``rows``.

    Parameters
    ----------
    ctype : str or sequence of (str, str)
        A type of :data:`C_INT_TYPES`, or a struct's ``(field, type)`` pairs (then ``case_t`` is defined and
        ``CASES`` is ``case_t CASES[]``, one row per struct).
    rows : sequence
        With a type name: integers (``CASES[]``) or equal-length tuples of them (``CASES[][k]``); with fields:
        tuples of one integer per field.
    """
    rows = list(rows)
    if not rows:
        raise ValueError("no cases")
    if isinstance(ctype, str):
        head, decl = "", f"static const {ctype} CASES[]"
        if isinstance(rows[0], (tuple, list)):
            width = len(rows[0])
            if any(len(r) != width for r in rows):
                raise ValueError(f"rows of different lengths (the first has {width})")
            decl += f"[{width}]"
            body = ["{" + ", ".join(c_literal(v, ctype) for v in r) + "}" for r in rows]
        else:
            body = [c_literal(v, ctype) for v in rows]
    else:
        fields = list(ctype)
        head = "typedef struct { " + " ".join(f"{t} {n};" for n, t in fields) + " } case_t;\n"
        decl = "static const case_t CASES[]"
        if any(len(r) != len(fields) for r in rows):
            raise ValueError(f"a row without one value per field ({', '.join(n for n, _ in fields)})")
        body = ["{" + ", ".join(c_literal(v, t) for v, (_, t) in zip(r, fields)) + "}" for r in rows]
    return f"{head}#define N_CASES {len(rows)}u\n{decl} PROGMEM = {{\n" + ",\n".join(body) + "};\n"


def write_cases(folder, ctype, rows) -> Path:
    """Write ``folder/cases.h`` (:func:`cases_header`); its path."""
    path = Path(folder) / "cases.h"
    path.write_text(cases_header(ctype, rows))
    return path


def case_loop(headers, body: str, setup: str = "", after: str = "") -> str:
    """A program over ``cases.h``: :data:`PRELUDE`, ``#include`` of each of ``headers`` and of ``cases.h``, and a
    ``main`` that runs ``uart_init()``, ``setup``, then ``body`` for each ``i`` below ``N_CASES`` (``uint16_t i``),
    then ``after``, and stops (an endless empty loop: the run ends on the byte count)."""
    inc = "".join(f'#include "{h}"\n' for h in headers)
    body, setup, after = (t.lstrip("\n") for t in (body, setup, after))
    return (f"{PRELUDE}{inc}#include \"cases.h\"\nint main(void)\n{{\n  uint16_t i;\n  uart_init();\n{setup}"
            f"  for (i = 0; i < N_CASES; i++) {{\n{body}  }}\n{after}  for (;;) {{ }}\n}}\n")


def build(folder, program: str, include_dirs=(), sources=(), flags=("-std=gnu11",)) -> Path:
    """Compile ``program`` (C source text) with ``avr-gcc -mmcu=atmega328p -Os`` into ``folder/t.elf``.

    ``folder`` itself comes first on the include path (its ``cases.h``), then ``include_dirs``; ``sources`` are
    further C files linked in (the runtime's ``wncs_fixed.c``). A compiler error fails the test with its output."""
    folder = Path(folder)
    src, elf = folder / "t.c", folder / "t.elf"
    src.write_text(program)
    cmd = ["avr-gcc", "-mmcu=atmega328p", "-Os", *flags, f"-I{folder}", *(f"-I{d}" for d in include_dirs),
           "-o", str(elf), str(src), *(str(s) for s in sources)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    if r.returncode != 0:
        pytest.fail(f"avr-gcc failed on {src}:\n{r.stderr}", pytrace=False)
    return elf


def run_elf(elf, n_bytes: int, max_cycles: int, harness=None) -> bytes:
    """Run ``elf`` until it has written ``n_bytes`` to USART0 (taken in steps of :data:`STEP_BYTES` byte
    times), then one step more (so that a program writing too much is seen); the bytes.

    Fails the test with one line when ``max_cycles`` pass before ``n_bytes`` have come."""
    step = STEP_BYTES * BYTE_CYCLES
    out = bytearray()
    with AvrChip(elf, harness) as chip:
        while len(out) < n_bytes:
            if chip.cycle >= max_cycles:
                pytest.fail(f"{Path(elf).name}: {len(out)} of {n_bytes} output bytes after {chip.cycle:,} cycles "
                            f"(the limit {max_cycles:,}): the program stopped writing or is slower than expected",
                            pytrace=False)
            chip.run_until(min(chip.cycle + step, max_cycles))
            out += bytes(int(x) for x in chip.take_tx()[1])
        chip.run_until(chip.cycle + step)
        out += bytes(int(x) for x in chip.take_tx()[1])
    return bytes(out)


def run_program(folder, program: str, n_bytes: int, max_cycles: int, include_dirs=(), sources=(),
                flags=("-std=gnu11",), harness=None) -> bytes:
    """:func:`build` then :func:`run_elf`: the ``n_bytes`` (or more) the program wrote."""
    return run_elf(build(folder, program, include_dirs, sources, flags), n_bytes, max_cycles, harness)
