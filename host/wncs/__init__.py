"""wncs: wireless networked speed control of DC servo motors.

Data flows one way: measurement (:mod:`wncs.design.ident`) -> model
(:mod:`wncs.design.discretize`) -> design (:mod:`wncs.design.pi`, :mod:`wncs.design.delay`,
:mod:`wncs.sim.smith`, :mod:`wncs.design.stability`, :mod:`wncs.design.pipeline`) -> generated
firmware (:mod:`wncs.firmware.fixedpoint`, :mod:`wncs.firmware.protocol`, :mod:`wncs.firmware.project`)
-> emulation (:mod:`wncs.sim.network`, :mod:`wncs.sim.emulator`).

The reference is the thesis "Development of Embedded Speed Control System for
DC Servo Motor using Wireless Communication" (NIT Silchar, 2019); docstrings
cite its equations, and ``docs/thesis-errata.md`` lists where wncs differs.
"""

__version__ = "0.1.0"
__all__ = ["__version__"]
