# SPDX-License-Identifier: MIT
"""A ``select`` shim for the emulator: whether the log port (the board's REPL stdout) takes bytes now.

The generated board layer sends log bytes only when ``select.poll`` says its stdout is writable (the
rp2 and esp32 ports answer from the USB CDC's free space), so that a host that stops reading never
holds the loop. Here the emulator decides: ``WRITABLE[0]`` (True by default) is what every poll of
POLLOUT answers; a test sets it False to be a terminal that stopped reading. POLLIN is never ready
(the REPL's input is the emulator's ``usb`` bytes, read by the board layer's usb_read_byte).
Nothing allocates after poll(): ipoll returns a preallocated tuple (MicroPython's returns the poll
object itself as its iterator).
"""

__all__ = ["POLLIN", "POLLOUT", "POLLERR", "POLLHUP", "WRITABLE", "poll"]

POLLIN = 1
POLLOUT = 4
POLLERR = 8
POLLHUP = 16
WRITABLE = [True]


_NONE = ()


class _Poll:
    def __init__(self):
        self.obj = None
        self.mask = 0
        self.one = ((None, 0),)

    def register(self, obj, mask=POLLIN | POLLOUT):
        self.obj = obj
        self.mask = mask
        self.one = ((obj, POLLOUT),)

    def unregister(self, obj):
        self.obj = None

    def ipoll(self, timeout=-1, flags=0):
        """What is ready now: a preallocated tuple (iterating it allocates nothing, as the real ipoll)."""
        if self.obj is not None and (self.mask & POLLOUT) and WRITABLE[0]:
            return self.one
        return _NONE

    def poll(self, timeout=-1):
        return list(self.ipoll(timeout))


def poll():
    return _Poll()
