"""Static check of an AVR ELF's hot path : what the code reachable from a root function calls.

A test tool (like ``goldens.py``), used by ``tests/sim/test_simavr.py``. It reads ``avr-objdump -d -C``
of an ELF built exactly as for the board, follows every direct ``call``/``rcall``/``jmp``/``rjmp``
from a root function through the functions it reaches (libgcc helpers are leaves), and reports

* a call of a division helper (``__udivmod*``, ``__divmod*``: the ATmega328P has no divide
  instruction, each costs ~200-600 cycles),
* a call of a 32x32 (or wider) multiply (``__mulsi3``, ``__muldi3``, ``__muluhisi3`` and
  ``__mulshisi3``: a 32-bit operand; the 16x16->32 helpers ``__umulhisi3``, ``__mulhisi3``,
  ``__usmulhisi3`` are allowed),
* a shift by a run-time count: a call of ``__ashlsi3``/``__ashrsi3``/``__lshrsi3`` (or the 64-bit
  ones), or the inline form avr-gcc emits, a loop whose body is only shift/rotate instructions
  (``lsl lsr asr rol ror``, ``add r,r``/``adc r,r``) closed by a counter ``dec`` and a backward
  branch, whose counter is not loaded with a constant (``ldi``) right before the loop (a constant
  count loop, e.g. ``ldi r24, 14`` for ``x >> 14`` at -Os, is a constant shift and allowed),
* an indirect call (``icall``/``ijmp``): its target is unknown, so the check could not see it.

``excluded`` names prefixes of functions not followed (the log's Print/SoftwareSerial code).

Code labels inside a function (the Uno link driver's profiler marks ``wncs_link_read_N`` and
``wncs_link_avail_N``, :data:`LABELS`) are printed by avr-objdump like function headers; they are
folded into the function they sit in (a jump to ``<wncs_link_read_N+0x..>`` is a jump inside it).
"""

from __future__ import annotations

import re
import subprocess
from dataclasses import dataclass, field

__all__ = ["DIVISION", "MUL32", "SHIFT_CALLS", "LABELS", "Finding", "disassemble", "reachable", "check",
           "functions_with_label"]

#: Division helpers of libgcc (prefixes).
DIVISION = ("__udivmod", "__divmod")
#: Multiplies with a 32-bit (or wider) operand.
MUL32 = ("__mulsi3", "__muldi3", "__muluhisi3", "__mulshisi3", "__umulsidi3", "__mulsidi3")
#: Shift helpers (a shift by a run-time count).
SHIFT_CALLS = ("__ashlsi3", "__ashrsi3", "__lshrsi3", "__ashldi3", "__ashrdi3", "__lshrdi3")

#: Prefixes of code labels that are not functions (templates/boards/uno_link_uart.h.j2's profiler marks).
LABELS = ("wncs_link_read_", "wncs_link_avail_")

_SHIFT_OPS = {"lsl", "lsr", "asr", "rol", "ror"}
_LOOP_OPS = _SHIFT_OPS | {"add", "adc", "dec", "subi", "sbci"}


@dataclass
class Finding:
    """One forbidden construct: its kind, the function it is in and the address."""

    kind: str
    function: str
    address: int
    detail: str = ""

    def __str__(self) -> str:
        return f"{self.kind} in {self.function} at {self.address:#x}{': ' + self.detail if self.detail else ''}"


@dataclass
class _Fn:
    name: str
    ins: list = field(default_factory=list)  # (address, mnemonic, operands)


def disassemble(elf) -> dict[str, _Fn]:
    """Function name (demangled, as avr-objdump prints it) -> its instructions.

    A code label of :data:`LABELS` maps to the function it lies in (the same ``_Fn``)."""
    dis = subprocess.run(["avr-objdump", "-d", "-C", str(elf)], capture_output=True, text=True, check=True).stdout
    funcs: dict[str, _Fn] = {}
    cur = None
    for line in dis.splitlines():
        m = re.match(r"^([0-9a-f]+) <(.+)>:$", line)
        if m:
            if cur is not None and m.group(2).startswith(LABELS):
                funcs[m.group(2)] = cur  # a label inside cur, not a function
            else:
                cur = funcs.setdefault(m.group(2), _Fn(m.group(2)))
            continue
        m = re.match(r"^\s+([0-9a-f]+):\t(?:[0-9a-f]{2} )+\s*\t(\S+)\s*(.*)$", line)
        if cur is not None and m:
            cur.ins.append((int(m.group(1), 16), m.group(2), m.group(3)))
    return funcs


def _targets(fn: _Fn, funcs: dict[str, _Fn]):
    """Functions fn transfers control to: (name, address of the instruction)."""
    for a, op, args in fn.ins:
        if op in ("call", "rcall", "jmp", "rjmp"):
            m = re.search(r"<([^>+]+)(?:\+0x[0-9a-f]+)?>", args)
            if not m:
                continue
            t = funcs[m.group(1)].name if m.group(1) in funcs else m.group(1)  # a label: its function
            if t != fn.name:
                yield t, a


def functions_with_label(funcs: dict[str, _Fn], prefix: str) -> set[str]:
    """Names of the functions that hold a code label starting with ``prefix``."""
    return {f.name for n, f in funcs.items() if n.startswith(prefix) and n != f.name}


def reachable(funcs: dict[str, _Fn], root: str, excluded=()) -> set[str]:
    """Names of the functions reachable from ``root`` (itself included); ``__`` helpers are leaves."""
    seen, todo = set(), [root]
    while todo:
        f = todo.pop()
        if f in seen or f not in funcs or f.startswith(tuple(excluded)):
            continue
        seen.add(f)
        if f.startswith("__"):
            continue
        todo += [t for t, _ in _targets(funcs[f], funcs)]
    return seen


def _shift_loops(fn: _Fn):
    """Inline shift loops with a run-time count in fn: (address of the backward branch, counter)."""
    ins = fn.ins
    at = {a: i for i, (a, _, _) in enumerate(ins)}
    for i, (a, op, args) in enumerate(ins):
        m = re.match(r"\.(-\d+)", args) if op.startswith("br") else None
        if not m:
            continue
        start = at.get(a + 2 + int(m.group(1)))
        if start is None:
            continue
        body = ins[start:i]
        if not body or not all(o in _LOOP_OPS for _, o, _ in body):
            continue
        shifts = [(o, x) for _, o, x in body if o in _SHIFT_OPS
                  or (o in ("add", "adc") and len({r.strip() for r in x.split(",")}) == 1)]
        counter = next((x.split(",")[0].strip() for _, o, x in body if o in ("dec", "subi")), None)
        if not shifts or counter is None:
            continue
        # the count: an ldi of the counter among the few instructions before the loop (or before the
        # rjmp into it) is a constant; anything else (a mov, an andi of a variable) is a run-time count
        before = ins[max(0, start - 4):start]
        if not any(o == "ldi" and x.split(",")[0].strip() == counter for _, o, x in before):
            yield a, counter


def check(elf, root: str, excluded=(), funcs: dict[str, _Fn] | None = None) -> tuple[set[str], list[Finding]]:
    """(reachable functions, forbidden constructs) of the code reachable from ``root`` in ``elf``.

    ``root`` is matched as a prefix of a function name (LTO adds ``.lto_priv.N`` suffixes); exactly one
    function must match. ``funcs``: :func:`disassemble` of ``elf``, if the caller has it.
    """
    funcs = disassemble(elf) if funcs is None else funcs
    roots = [f for f in funcs if (f == root or f.startswith(root + ".") or f.startswith(root + "("))
             and funcs[f].name == f]
    if len(roots) != 1:
        raise ValueError(f"{elf}: root {root!r} matches {roots or 'no function'}")
    seen = reachable(funcs, roots[0], excluded)
    found: list[Finding] = []
    for f in sorted(seen):
        if f.startswith("__"):
            continue
        for t, a in _targets(funcs[f], funcs):
            if t.startswith(DIVISION):
                found.append(Finding("division", f, a, t))
            elif t.startswith(MUL32):
                found.append(Finding("32x32 multiply", f, a, t))
            elif t.startswith(SHIFT_CALLS):
                found.append(Finding("run-time shift", f, a, t))
        for a, op, _ in funcs[f].ins:
            if op in ("icall", "ijmp", "eicall", "eijmp"):
                found.append(Finding("indirect call", f, a, op))
        for a, counter in _shift_loops(funcs[f]):
            found.append(Finding("run-time shift", f, a, f"inline loop counted by {counter}"))
    return seen, found
