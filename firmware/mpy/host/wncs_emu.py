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
  Q                      sat_events ticks_missed loops
  M n log                gc.mem_alloc() growth (bytes) over n loop() calls of a controller, each fed one
                         sensor frame (the allocation check); log 0/1: without/with its log line
  X                      exit
"""

import sys

HOST = sys.path[0]
PROJECT = sys.argv[1]
sys.path.insert(1, PROJECT + "/lib")
sys.path.insert(1, PROJECT)

import binascii  # noqa: E402
import gc  # noqa: E402

import machine  # noqa: E402
import time  # noqa: E402

import main  # noqa: E402
import wncs_board  # noqa: E402
import wncs_fixed  # noqa: E402

out = open("/dev/fd/" + sys.argv[2], "w")
loops = 0
ticks_missed = 0
writes_seen = 0


def _uart():
    return machine._uarts.get(wncs_board.LINK_UART)


def step(now, tick, rx):
    global loops, writes_seen
    time.NOW[0] = now
    u = _uart()
    if rx and u is not None:
        u.push(rx)
    if tick >= 0:
        p = machine._pins.get(wncs_board._enc.ident) if wncs_board._enc is not None else None
        if p is not None and p.handler is not None:
            h = p.handler
            for _ in range(tick if tick < 0xFFFF else 0xFFFF):
                h(p)
        for t in machine._timers:
            if t.callback is not None:
                t.callback(t)
    loops += 1
    main.loop()
    flags = 0
    if wncs_board._pwm_writes != writes_seen:
        writes_seen = wncs_board._pwm_writes
        flags = 1
    parts = [str(flags), str(wncs_board._pwm_q12), str(wncs_board._pwm_counts), str(wncs_board._pwm_writes)]
    if u is not None and u.tx_len:
        data, ends = u.take()
        start = 0
        for e in ends:
            parts.append(binascii.hexlify(data[start:e]).decode())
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
    gc.collect()
    gc.disable()
    grown = 0
    for k in range(n):
        time.NOW[0] = 1000 + 20 * k
        u.push(frames[k])
        u.tx_len = 0
        u.n_chunks = 0
        a = gc.mem_alloc()
        main.loop()
        grown += gc.mem_alloc() - a
    gc.enable()
    return grown


while True:
    line = sys.stdin.readline()
    if not line:
        break
    f = line.split()
    if not f:
        continue
    c = f[0]
    try:
        if c == "T":
            r = step(int(f[1]), int(f[2]), binascii.unhexlify(f[3]) if len(f) > 3 else b"")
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
            r = "%d %d %d" % (wncs_fixed.sat_events, wncs_board._ticks_missed, loops)
        elif c == "M":
            r = str(alloc_check(int(f[1]), int(f[2]) if len(f) > 2 else 0))
        elif c == "X":
            out.write("bye\n")
            break
        else:
            r = "E unknown command " + c
    except Exception as e:  # the host side raises one clear line
        r = "E " + type(e).__name__ + ": " + str(e)
    out.write(r + "\n")

