"""A generated node, host-built (:mod:`wncs.sim.nodebuild`), driven through ctypes.

Every :class:`Node` loads a private copy of its library (a new inode, so the
dynamic loader does not share it), so two nodes of the same role, or
successive runs, never share globals. The host layer's interface
(``firmware/host/wncs_host.cpp``): ``millis()`` set from Python, byte FIFOs
per serial port (0 log/USB, 1 link, 2 AT), the tick raised with an encoder
count, the PWM recorded, the CRC-valid frames the node read.
"""

from __future__ import annotations

import _ctypes
import ctypes
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from wncs.errors import WncsError
from wncs.firmware.protocol import COUNTERS
from wncs.sim.nodebuild import HOST_ABI

__all__ = ["Node", "LOG_PORT", "LINK_PORT", "FRAME_DTYPE"]

#: Serial port numbers of the host layer.
LOG_PORT, LINK_PORT = 0, 1
#: One frame record of ``wncs_host_frames``.
FRAME_DTYPE = np.dtype([("t_ms", "<u4"), ("loop", "<u4"), ("id", "u1"), ("len", "u1"), ("payload", "u1", (14,))])
_TX_CAP = 1 << 14
_LENS_CAP = 256

class Node:
    """One node instance: a private copy of a host-built library, driven through ctypes.

    Parameters
    ----------
    library : path
        From :func:`build_node`. It is copied (new inode) and the copy is
        loaded and unlinked, so every :class:`Node` has its own globals.
    """

    def __init__(self, library: str | os.PathLike):
        library = Path(library)
        fd, tmp = tempfile.mkstemp(suffix=".so", prefix="wncs-node-", dir=library.parent)
        os.close(fd)
        try:
            shutil.copyfile(library, tmp)
            lib = ctypes.CDLL(tmp, mode=os.RTLD_LOCAL | os.RTLD_NOW)
        finally:
            os.unlink(tmp)
        self._lib = lib
        if lib.wncs_host_abi() != HOST_ABI:
            raise WncsError(f"{library} was built for another host ABI; delete the build folder {library.parent}")
        u32, i32, p = ctypes.c_uint32, ctypes.c_int32, ctypes.c_void_p
        lib.wncs_host_step.argtypes = [u32, ctypes.c_char_p, u32, i32]
        lib.wncs_host_step.restype = u32
        lib.wncs_host_bind.argtypes = [p, u32, p, u32, p]
        lib.wncs_host_setup.argtypes = [u32]
        lib.wncs_host_set_time.argtypes = [u32]
        lib.wncs_host_tick.argtypes = [ctypes.c_uint16]
        lib.wncs_host_push.argtypes = [ctypes.c_int, ctypes.c_char_p, u32]
        lib.wncs_host_pop.argtypes = [ctypes.c_int, p, u32]
        lib.wncs_host_pop.restype = u32
        lib.wncs_host_pending.argtypes = [ctypes.c_int]
        lib.wncs_host_pending.restype = u32
        lib.wncs_host_capture.argtypes = [ctypes.c_int, ctypes.c_int]
        lib.wncs_host_frames.argtypes = [p, u32]
        lib.wncs_host_frames.restype = u32
        lib.wncs_host_frame_record_size.restype = u32
        lib.wncs_host_set_analog.argtypes = [ctypes.c_int, ctypes.c_int]
        lib.wncs_host_sat_events.restype = u32
        lib.wncs_host_loops.restype = u32
        lib.wncs_host_ticks_missed.restype = u32
        if lib.wncs_host_frame_record_size() != FRAME_DTYPE.itemsize:
            raise WncsError(f"{library}: frame record layout mismatch; delete the build folder {library.parent}")
        self.pwm_max = int(lib.wncs_host_pwm_max())
        #: full scale of the duties the node computes (its log): the board's PWM counts
        self.duty_max = self.pwm_max
        self.word_bits = int(lib.wncs_host_word_bits())
        self._tx = ctypes.create_string_buffer(_TX_CAP)
        self._lens = (ctypes.c_uint16 * _LENS_CAP)()
        self._pwm = (ctypes.c_uint32 * 3)()
        lib.wncs_host_bind(self._tx, _TX_CAP, self._lens, _LENS_CAP, self._pwm)
        # the hot path: a second function object without argtypes (ctypes converts plain ints
        # and bytes itself, three times faster); every argument is an int < 2^31 or bytes/None
        self._step = lib["wncs_host_step"]
        self._step.restype = ctypes.c_uint32
        self._txmv = memoryview(self._tx).cast("B")

    # -- driving
    def setup(self, now_ms: int = 0, session: int | None = None) -> None:
        """Set ``millis()`` and call the sketch's ``setup()``; ``session``: what the board draws at this boot
        (an authenticated plant's ``wncs_board_session()``; default 1)."""
        if session is not None:
            self._lib.wncs_host_set_session(ctypes.c_uint32(int(session) & 0xFFFFFFFF))
        self._lib.wncs_host_setup(int(now_ms))

    def step(self, now_ms: int, rx: bytes | None = None, tick: int | None = None) -> list[bytes]:
        """Set ``millis()``, push link RX bytes, raise a tick (encoder counts), run ``loop()`` once.

        Returns
        -------
        list of bytes
            What the node wrote to its link, one item per ``write`` call.
        """
        n = self._lib.wncs_host_step(int(now_ms), rx or None, len(rx) if rx else 0, -1 if tick is None else int(tick))
        return self._chunks(n & 0xFFFF)

    def _chunks(self, n: int) -> list[bytes]:
        if not n:
            return []
        lens = self._lens
        if n == 1:
            return [bytes(self._txmv[:lens[0]])]
        sizes = lens[:n]
        data = bytes(self._txmv[:sum(sizes)])
        out, o = [], 0
        for s in sizes:
            out.append(data[o:o + s])
            o += s
        return out

    def pwm(self) -> tuple[int, int, int]:
        """(last duty Q12, its board PWM counts, number of PWM writes)."""
        return int(self._pwm[0]), int(self._pwm[1]), int(self._pwm[2])

    def push(self, port: int, data: bytes) -> None:
        """Bytes into the RX FIFO of a port (0 log/USB, 1 link, 2 AT)."""
        self._lib.wncs_host_push(port, data, len(data))

    def pop(self, port: int) -> bytes:
        """Everything a port transmitted since the last pop."""
        n = self._lib.wncs_host_pending(port)
        if not n:
            return b""
        buf = ctypes.create_string_buffer(n)
        got = self._lib.wncs_host_pop(port, buf, n)
        return buf.raw[:got]

    def capture(self, port: int, on: bool) -> None:
        """Keep (True) or discard (False) what a port transmits."""
        self._lib.wncs_host_capture(port, 1 if on else 0)

    def set_analog(self, pin: int, value: int) -> None:
        """What ``analogRead(pin)`` returns (0..1023)."""
        self._lib.wncs_host_set_analog(pin, value)

    def frames(self) -> np.ndarray:
        """CRC-valid frames the node read from its link since the last call (structured array)."""
        out = []
        while True:
            buf = np.zeros(4096, dtype=FRAME_DTYPE)
            n = self._lib.wncs_host_frames(buf.ctypes.data, buf.size)
            out.append(buf[:n])
            if n < buf.size:
                break
        return np.concatenate(out)

    def counters(self) -> dict:
        """The link decoder's counters (``wncs.firmware.protocol.COUNTERS``; duplicate/stale are not judged: 0)."""
        arr = (ctypes.c_uint32 * 7)()
        self._lib.wncs_host_counters(arr)
        return dict(zip(COUNTERS, map(int, arr)))

    @property
    def loops(self) -> int:
        """``loop()`` calls so far."""
        return int(self._lib.wncs_host_loops())

    @property
    def sat_events(self) -> int:
        """``wncs_sat_events`` of the node's fixed-point runtime."""
        return int(self._lib.wncs_host_sat_events())

    @property
    def ticks_missed(self) -> int:
        """Ticks raised before the node took the previous one."""
        return int(self._lib.wncs_host_ticks_missed())

    def close(self) -> None:
        """Unload the library (the node must not be used afterwards)."""
        lib, self._lib = getattr(self, "_lib", None), None
        if lib is not None:
            try:
                _ctypes.dlclose(lib._handle)
            except Exception:  # pragma: no cover - best effort
                pass
