# SPDX-License-Identifier: MIT
"""The emulator's driver of one generated MicroPython node, run by the MicroPython unix port.

    micropython wncs_emu.py PROJECT FD

The folder of this script comes first on sys.path (the ``machine`` and ``time`` shims), then
PROJECT and PROJECT/lib, as on the board. Commands, one per line on stdin; one reply line each
on file descriptor FD (stdout is the node's REPL: its log):

  S now [session]        millis() = now, main.setup() (an authenticated plant's session: default 1)
  T now tick [hexrx]     millis() = now, the link RX bytes pushed, if tick >= 0: `tick` encoder
                         edges (the Pin IRQ handler called that often) and the Timer callback;
                         then main.loop() once. Reply: flags q12 counts writes hexchunk...
                         (flags 1: the PWM was written in this call)
  A pin value            what ADC(pin).read_u16() returns
  Q                      sat_events ticks_missed loops alloc_bytes measured_steps log_dropped
                         (log_dropped: the node's wncs_log.Log.dropped, -1 for a node without one)
  W writable             the REPL's stdout takes bytes (1) or not (0: a host that stopped reading), as
                         the board layer's select.poll sees it (the select shim's WRITABLE)
  L measure lock         measure 0/1: from now on, gc.mem_alloc() growth over each T's node code (the edge
                         handler, the Timer callback, loop()) adds to alloc_bytes (the GC off meanwhile);
                         lock 0/1: that code runs under micropython.heap_lock() (an allocation raises
                         MemoryError, replied as E)
  M n log                gc.mem_alloc() growth (bytes) over n loop() calls of a controller, each fed one
                         sensor frame (the allocation check); log 0/1: without/with its log line
  X                      exit
"""

import sys

HOST = sys.path[0]
PROJECT = sys.argv[1]
sys.path.insert(1, PROJECT + "/lib")
sys.path.insert(1, PROJECT)

import gc  # noqa: E402
import micropython  # noqa: E402

import machine  # noqa: E402
import time  # noqa: E402

import select  # noqa: E402  (the shim: the REPL's stdout writable or not)

import main  # noqa: E402
import wncs_board  # noqa: E402
import wncs_fixed  # noqa: E402

try:  # the unix port: binascii, files and sys.stdin
    from binascii import hexlify, unhexlify
    _out = open("/dev/fd/" + sys.argv[2], "w")
    readline = sys.stdin.readline

    def reply(s):
        _out.write(s)   # unbuffered (flush() on a pipe is EINVAL on the unix port)
except ImportError:  # the 32-bit VM (no extmod): its wncs_vm32 module does the I/O
    import wncs_vm32
    _fd = int(sys.argv[2])
    readline = wncs_vm32.readline

    def reply(s):
        wncs_vm32.write(_fd, s)

    def hexlify(b):
        return "".join("%02x" % c for c in b)

    def unhexlify(h):
        return bytes(int(h[i:i + 2], 16) for i in range(0, len(h), 2))
loops = 0
ticks_missed = 0
writes_seen = 0
measure = 0
lock = 0
alloc_bytes = 0
measured = 0


def _uart():
    return machine._uarts.get(wncs_board.LINK_UART)


def node_code(tick, p):
    """What the board runs between two commands: `tick` encoder edges and the Timer callback, then loop()
    (index loops only: a range or list iterator would be the driver's allocation, not the node's)."""
    if tick >= 0:
        if p is not None and p.handler is not None:
            h = p.handler
            n = tick if tick < 0xFFFF else 0xFFFF
            ts_us = wncs_board.TS_MS * 1000
            us = time.US
            i = 0
            while i < n:
                us[0] = ((i + 1) * ts_us) // n - ts_us   # the sample's edges spread over it, the last one now
                h(p)
                i += 1
            us[0] = 0
        timers = machine._timers
        i = 0
        while i < len(timers):
            t = timers[i]
            if t.callback is not None:
                t.callback(t)
            i += 1
    main.loop()


def metered(locked, tick, p):
    """node_code(tick, p) and the heap bytes it allocates (gc.mem_alloc(), the GC off meanwhile; collected
    before when the heap runs low); locked: under micropython.heap_lock(), where an allocation raises."""
    if gc.mem_free() < 32768:
        gc.collect()
    gc.disable()
    a = gc.mem_alloc()
    if locked:
        micropython.heap_lock()
    try:
        node_code(tick, p)
    finally:
        if locked:
            micropython.heap_unlock()
        grown = gc.mem_alloc() - a
        gc.enable()
    return grown


def step(now, tick, rx):
    global loops, writes_seen, alloc_bytes, measured
    time.NOW[0] = now
    u = _uart()
    if rx and u is not None:
        u.push(rx)
    p = machine._pins.get(wncs_board._enc.ident) if (tick >= 0 and wncs_board._enc is not None) else None
    loops += 1
    if measure:
        alloc_bytes += metered(lock, tick, p)
        measured += 1
    else:
        node_code(tick, p)
    flags = 0
    if wncs_board._pwm_writes != writes_seen:
        writes_seen = wncs_board._pwm_writes
        flags = 1
    parts = [str(flags), str(wncs_board._pwm_q12), str(wncs_board._pwm_counts), str(wncs_board._pwm_writes)]
    if u is not None and u.tx_pending():
        data, ends = u.take()
        start = 0
        for e in ends:
            h = hexlify(data[start:e])
            parts.append(h if isinstance(h, str) else h.decode())
            start = e
    return " ".join(parts)


def alloc_check(n, log):
    """gc.mem_alloc() growth over n control steps (frames pushed before each, outside the count)."""
    import wncs_protocol as P

    node = main.node
    node.log = bool(log)
    frame = bytearray(P.SENSOR_FRAME_LEN)
    frames = []
    for k in range(n):
        if P.TAG_LEN:   # the authenticated link: frames of one session, tagged under the node's key
            P.encode_sensor(frame, k & 0xFF, 40 + (k * 7) % 60, node.seq, 3, 0, 0x5EC5, 0x1234, 0, k, node.tagger)
        else:
            P.encode_sensor(frame, k & 0xFF, 40 + (k * 7) % 60, node.seq, 3, 0)
        frames.append(bytes(frame))
    u = _uart()
    grown = 0
    for k in range(n):
        time.NOW[0] = 1000 + 20 * k
        u.push(frames[k])
        u.clear_tx()
        grown += metered(0, -1, None)   # loop() alone
    return grown


while True:
    line = readline()
    if not line:
        break
    f = line.split()
    if not f:
        continue
    c = f[0]
    try:
        if c == "T":
            r = step(int(f[1]), int(f[2]), unhexlify(f[3]) if len(f) > 3 else b"")
        elif c == "S":
            time.NOW[0] = int(f[1])
            if hasattr(wncs_board, "session"):   # an authenticated plant: the emulator's session, as the host C's
                s = int(f[2]) if len(f) > 2 else 1
                wncs_board.session = lambda: ((s >> 16) & 0xFFFF, s & 0xFFFF)
            main.setup()
            r = "ok"
        elif c == "A":
            machine._analog[int(f[1])] = int(f[2])
            r = "ok"
        elif c == "Q":
            lg = getattr(getattr(main, "node", None), "logger", None)
            r = "%d %d %d %d %d %d" % (wncs_fixed.sat_events_get(), wncs_board._ticks_missed, loops, alloc_bytes, measured,
                                       lg.dropped if lg is not None else -1)
        elif c == "W":
            select.WRITABLE[0] = f[1] != "0"
            r = "ok"
        elif c == "L":
            measure = int(f[1])
            lock = int(f[2]) if len(f) > 2 else 0
            r = "ok"
        elif c == "M":
            r = str(alloc_check(int(f[1]), int(f[2]) if len(f) > 2 else 0))
        elif c == "X":
            reply("bye\n")
            break
        else:
            r = "E unknown command " + c
    except Exception as e:  # the host side raises one clear line
        r = "E " + type(e).__name__ + ": " + str(e)
    reply(r + "\n")

