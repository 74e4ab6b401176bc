# SPDX-License-Identifier: MIT
"""A log line that never delays control: the MicroPython twin of firmware/wncs_log.c.

The node's step only stores a line's integers (``v[0..n-1]``, then :meth:`Log.line`: no formatting,
no write). :meth:`Log.pump`, called by ``loop()`` outside the control step, formats the pending line into
a preallocated buffer (decimal by subtracting powers of ten, as the C does) and gives the board as much
of it as the port takes at once (``board.log_write``: it never waits). A line that arrives while the
previous one is still being sent is dropped and counted (:attr:`Log.dropped`), so the log is limited to
what the port carries and a host that stops reading (a closed terminal, a paused ``mpremote``) never
holds the loop. The text is the C's: decimal integers separated by ``,``, lines ended by ``\\r\\n``, the
header line first when asked. Nothing allocates after construction.
"""

from array import array

from wncs_fixed import micropython

__all__ = ["MAX_FIELDS", "Log"]

#: fields per line (WNCS_LOG_MAX_FIELDS)
MAX_FIELDS = 10
_POW10 = (1000000000, 100000000, 10000000, 1000000, 100000, 10000, 1000, 100, 10, 1)


class Log:
    """One pending line at a time (wncs_log_t).

    Parameters
    ----------
    board : module
        The board layer: ``log_write(buf, off, n)`` sends up to ``n`` bytes of ``buf`` from ``off`` if the
        port takes them now and returns how many it sent (0: not now).
    header : str
        The role's header line (without the line end).
    """

    def __init__(self, board, header):
        self.board = board
        self.v = array("i", [0] * MAX_FIELDS)   # the line's values, written by the step
        self.hdr = bytes(header, "ascii")
        self.buf = bytearray(len(self.hdr) + 2 + MAX_FIELDS * 12 + 2)
        self.n = 0
        self.header = 0
        self.state = 0     # 0 idle, 1 stored (not formatted), 2 being sent
        self.pos = 0
        self.end = 0
        self.dropped = 0   # lines dropped because the previous one was not sent (saturates at 65535)

    def idle(self):
        """1 if nothing is waiting to be sent (wncs_log_idle)."""
        return 1 if self.state == 0 else 0

    @micropython.native
    def line(self, header, n):
        """Queue the line of ``v[0..n-1]`` (after the header line if ``header``): 1, or 0 if the previous
        line is still being sent (this one is dropped and counted: wncs_log_line)."""
        if self.state != 0:
            if self.dropped < 0xFFFF:
                self.dropped += 1
            return 0
        self.n = MAX_FIELDS if n > MAX_FIELDS else n
        self.header = 1 if header else 0
        self.state = 1
        return 1

    @micropython.native
    def _format(self):
        """The pending line's text into buf: its length."""
        b = self.buf
        k = 0
        if self.header:
            h = self.hdr
            for i in range(len(h)):
                b[k] = h[i]
                k += 1
            b[k] = 13
            b[k + 1] = 10
            k += 2
        v = self.v
        n = self.n
        for f in range(n):
            x = v[f]
            if x < 0:
                b[k] = 45   # '-'
                k += 1
                x = -x
            started = 0
            for i in range(10):
                p = _POW10[i]
                d = 48
                while x >= p:
                    x -= p
                    d += 1
                if d != 48 or started or i == 9:
                    b[k] = d
                    k += 1
                    started = 1
            if f + 1 < n:
                b[k] = 44   # ','
                k += 1
        if n or not self.header:
            b[k] = 13
            b[k + 1] = 10
            k += 2
        return k

    @micropython.native
    def pump(self):
        """Format the pending line once, then send what the port takes now (never waits): 1 while part of
        it is left, 0 when idle (the sketch's log_pump)."""
        if self.state == 1:
            self.end = self._format()
            self.pos = 0
            self.state = 2
        if self.state == 2:
            self.pos += self.board.log_write(self.buf, self.pos, self.end - self.pos)
            if self.pos >= self.end:
                self.state = 0
        return 1 if self.state else 0
