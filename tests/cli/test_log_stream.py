"""``wncs log`` over a real pseudo-terminal for a million lines: constant memory, rotation, no line lost.

The node's side is the pty master written as fast as the reader takes it (a
blocking write, so the pty's flow control, not a sleep, paces it): about
40,000 lines/s here, 80 times a saturated 115200-baud link (about 480 plant
lines/s), so the same run is hours of a real node.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import tty

from conftest import ROOT
from wncs.firmware import protocol as P

N_LINES = 1_000_000
FIELDS = "t_ms,sample,counts,duty,missed,fault,glitches,step_max_us,overruns"


def _row(k: int) -> str:
    return f"{20 * k},{k},{k % 50},{k % 4096},{k % 3},{k % 4},{k % 7},{k % 9000},{k % 5}"


def _peak_rss_kib(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        return next(int(l.split()[1]) for l in f if l.startswith("VmHWM:"))


def _ends_with(path, tail: bytes) -> bool:
    try:
        with open(path, "rb") as f:
            f.seek(max(0, os.fstat(f.fileno()).st_size - len(tail)))
            return f.read() == tail
    except FileNotFoundError:
        return False


def test_a_million_lines_in_constant_memory_rotated_and_none_lost(tmp_path):
    master, slave = os.openpty()
    tty.setraw(slave)
    out = tmp_path / "run.csv"
    env = dict(os.environ, PYTHONPATH=str(ROOT / "host"))
    proc = subprocess.Popen([sys.executable, "-m", "wncs", "log", "--port", os.ttyname(slave), "-o", str(out),
                             "--flush-every", "0.2", "--rotate-mb", "4"], env=env, stderr=subprocess.PIPE,
                            text=True)
    try:
        time.sleep(1.0)                         # the port opened and its input flushed before the node talks
        data = (P.log_header("plant") + "\r\n" + "".join(_row(k) + "\r\n" for k in range(N_LINES))).encode()
        view, early = memoryview(data), None
        while view:
            n = os.write(master, view[:65536])
            view = view[n:]
            if early is None and len(view) < 0.9 * len(data):
                early = _peak_rss_kib(proc.pid)         # after 100,000 lines
        last, deadline = (_row(N_LINES - 1) + "\n").encode(), time.monotonic() + 60
        while not _ends_with(out, last) and time.monotonic() < deadline:
            time.sleep(0.2)                     # until the last line is flushed (every 0.2 s)
        late = _peak_rss_kib(proc.pid)
        proc.send_signal(signal.SIGINT)
        err = proc.communicate(timeout=30)[1]
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)
        os.close(slave)
    assert proc.returncode == 0, err
    assert f"wrote {N_LINES} rows" in err and "garbage=0" in err
    # A leak of one row per line (a list of six ints, >= 100 B) would add >= 85 MiB over the last 900,000
    # lines; 2 MiB covers the allocator's and the interpreter's own growth.
    assert late - early < 2048, (early, late)
    # rotated at 4 MiB (about 29 MB of CSV: 6 or 7 full files and the current one), oldest first; each
    # rotated file reached the limit and holds at most one line more, and each starts with the header
    full, size = 0, len(FIELDS) + 1
    for k in range(N_LINES):
        size += len(_row(k)) + 1
        if size >= 4 << 20:
            full, size = full + 1, len(FIELDS) + 1
    files = sorted(tmp_path.glob("run.*.csv"), key=lambda p: -int(p.name.split(".")[1])) + [out]
    assert full >= 5 and [p.name for p in files] == [f"run.{k}.csv" for k in range(full, 0, -1)] + ["run.csv"]
    rows = []
    for p in files:
        text = p.read_text()
        assert text.startswith(FIELDS + "\n") and text.endswith("\n")
        if p != out:
            assert 4 << 20 <= p.stat().st_size < (4 << 20) + 40
        rows += text.splitlines()[1:]
    assert len(rows) == N_LINES
    assert rows == [_row(k) for k in range(N_LINES)]       # every line, in order, once
