"""The MicroPython runtime as the bit-exact Python reference of the fixed-point algorithms, under CPython.

Each fixed-point algorithm (the saturating primitives, the DF-I filter, the PI, the RTT estimator,
the Smith predictor, the node steps) is written once in C (``firmware/``) and once in Python:
the MicroPython runtime of ``firmware/mpy/``, which imports under CPython too (``micropython.native``
is then the identity). This module loads it there, with the generated modules it imports (the
link protocol, :func:`wncs.firmware.protocol.render_py`, and the shared constants,
:func:`wncs.firmware.variants.render_py`), so the tests, the tools and the quantisation
report (:mod:`wncs.firmware.profilecost`) have one Python model of the C runtime, the very code a
MicroPython board runs.

Every :func:`load_runtime` gives a private set of module objects (the runtime keeps its word size in
module globals): two loads with different word sizes do not share state.
"""

from __future__ import annotations

import builtins
import importlib.util
import tempfile
import types
from pathlib import Path

from wncs.assets import mpy_runtime_dir
from wncs.firmware import protocol, variants

__all__ = ["RUNTIME_MODULES", "MODULES", "load_runtime", "load_module", "load_design"]

#: The runtime modules of ``firmware/mpy/`` (what a MicroPython project's ``lib/`` gets), in dependency order.
RUNTIME_MODULES = ("wncs_fixed.py", "wncs_df1.py", "wncs_pi.py", "wncs_rtt.py", "wncs_smith.py", "wncs_auth.py", "wncs_guard.py",
                   "wncs_log.py", "wncs_node.py")

#: The module names of a runtime namespace, in import order (generated ones first).
MODULES = ("wncs_variants", "wncs_protocol") + tuple(m[:-3] for m in RUNTIME_MODULES)

_GENERATED: Path | None = None


def _generated_dir() -> Path:
    """A folder (per process) with the generated modules the runtime imports."""
    global _GENERATED
    if _GENERATED is None:
        d = Path(tempfile.mkdtemp(prefix="wncs-mpyref-"))
        (d / variants.MODULE).write_text(variants.render_py(), encoding="utf-8")
        (d / "wncs_protocol.py").write_text(protocol.render_py(), encoding="utf-8")
        _GENERATED = d
    return _GENERATED


def _builtins_for(namespace: dict) -> dict:
    """The builtins of a runtime module: ``import`` resolves the runtime's own names from ``namespace``.

    Every import the runtime makes (at its top and inside functions, such as the controller's deferred
    ``from wncs_smith import ...``) then finds this load's modules, and ``sys.modules`` is never touched.
    """
    real = builtins.__import__

    def runtime_import(name, globals=None, locals=None, fromlist=(), level=0):
        if level == 0 and name in namespace:
            return namespace[name]
        return real(name, globals, locals, fromlist, level)

    table = dict(builtins.__dict__)
    table["__import__"] = runtime_import
    return table


def load_module(name: str, path: Path, namespace: dict) -> types.ModuleType:
    """Import ``path`` as module ``name``, resolving the runtime's imports from ``namespace``."""
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    mod.__dict__["__builtins__"] = _builtins_for(namespace)
    spec.loader.exec_module(mod)
    return mod


def load_runtime(word_bits: int = 32) -> types.SimpleNamespace:
    """The MicroPython runtime, configured for ``word_bits`` (32: the Due's; 16: the Uno's), as modules.

    Returns
    -------
    types.SimpleNamespace
        ``wncs_fixed``, ``wncs_df1``, ``wncs_pi``, ``wncs_rtt``, ``wncs_smith``, ``wncs_node``,
        ``wncs_protocol``, ``wncs_variants``: private module objects.
    """
    gen = _generated_dir()
    rt = mpy_runtime_dir()
    ns: dict = {}
    for name in MODULES:
        path = (gen if name in ("wncs_variants", "wncs_protocol") else rt) / f"{name}.py"
        ns[name] = load_module(name, path, ns)
    ns["wncs_fixed"].configure(int(word_bits))
    return types.SimpleNamespace(**ns)


def load_design(text: str) -> types.ModuleType:
    """A generated ``wncs_design.py`` (its text) as a module, as the runtime's node classes take it."""
    with tempfile.TemporaryDirectory(prefix="wncs-design-") as d:
        path = Path(d) / "wncs_design.py"
        path.write_text(text, encoding="utf-8")
        return load_module("wncs_design", path, {})
