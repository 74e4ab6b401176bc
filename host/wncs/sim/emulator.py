"""Host emulator: the generated node firmware, compiled for the host, in closed loop.

The emulator is four modules, one concern each, in the order a run uses them:

:mod:`wncs.sim.nodebuild`
    renders a node's project (:func:`generate_sources`) and compiles it with
    the host layer ``firmware/host`` into a cached shared library
    (:func:`build_node`), with the board facts of its manifest
    ``wncs-project.json``;
:mod:`wncs.sim.node`
    loads a private copy of a library and drives it through ctypes (:class:`Node`);
:mod:`wncs.sim.cosim`
    the event loop of the plant node, the controller node, the network and the
    motor (:func:`simulate`, :class:`SimConfig`);
:mod:`wncs.sim.simresult`
    the run's record by log-column name, matched with the frames and the
    network, and the float reference in shadow (:class:`SimResult`).

The motor is the one model :class:`wncs.sim.motor.Motor`. This module
re-exports the public names, so ``from wncs.sim.emulator import simulate``
keeps working.
"""

from __future__ import annotations

from wncs.sim.cosim import EMULATED_CONTROLLERS, SimConfig, simulate
from wncs.sim.node import Node
from wncs.sim.nodebuild import HOST_DIR, build_node, default_build_dir, generate_sources, host_compiler_available
from wncs.sim.simresult import SimResult

__all__ = [
    "HOST_DIR",
    "EMULATED_CONTROLLERS",
    "default_build_dir",
    "host_compiler_available",
    "generate_sources",
    "build_node",
    "Node",
    "SimConfig",
    "SimResult",
    "simulate",
]
