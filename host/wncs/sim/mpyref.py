"""The MicroPython runtime as the bit-exact Python reference, under CPython: :mod:`wncs.firmware.mpyref`.

It lives with the firmware (the quantisation report runs it); the emulator and the tests keep importing
it from here.
"""

from wncs.firmware.mpyref import MODULES, load_design, load_module, load_runtime

__all__ = ["MODULES", "load_runtime", "load_module", "load_design"]
