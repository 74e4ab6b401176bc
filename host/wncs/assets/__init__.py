"""The files wncs ships beside its Python code: Jinja2 templates, the C runtime and the board files.

They live in the project's top-level ``templates/``, ``firmware/`` and ``boards/`` folders (the
design card's layout) and are installed as the package data of four resource packages, mapped in
``pyproject.toml``::

    wncs.assets.templates  <-  templates/
    wncs.assets.runtime    <-  firmware/
    wncs.assets.boards     <-  boards/
    wncs.assets.mpy        <-  firmware/mpy/

so a wheel or a non-editable install is a complete tool, and an editable install reads the source
tree itself. Everything finds them through the import system here; nothing else in wncs
knows where they are. Run from a bare source checkout (``PYTHONPATH=host``, no install), the
resource packages do not exist and the folders are taken from the checkout beside ``host/``.
"""

from __future__ import annotations

from functools import lru_cache
import importlib.util
from pathlib import Path

__all__ = ["templates_dir", "runtime_dir", "host_layer_dir", "boards_dir", "mpy_runtime_dir", "mpy_host_dir"]


@lru_cache(maxsize=None)
def _package_dir(name: str) -> Path:
    """The folder of resource package ``wncs.assets.<name>`` as a real path.

    wncs is installed unzipped (pip always unpacks a wheel), so the resource package is a folder on
    disk; the compilers and Jinja2's loader need real paths.
    """
    spec = importlib.util.find_spec(f"wncs.assets.{name}")
    if spec is None:  # a source checkout on PYTHONPATH, not installed: the folders beside host/
        folder = {"templates": "templates", "runtime": "firmware", "boards": "boards", "mpy": "firmware/mpy"}[name]
        return Path(__file__).resolve().parents[3] / folder
    # the resource folders hold no Python, so they are namespace packages: their one search location
    # is the folder (resources.files() would give a MultiplexedPath, not a path the compilers can use)
    (location,) = list(spec.submodule_search_locations)
    return Path(location)


def templates_dir() -> Path:
    """The Jinja2 templates (``templates/``)."""
    return _package_dir("templates")


def runtime_dir() -> Path:
    """The portable C runtime (``firmware/``)."""
    return _package_dir("runtime")


def host_layer_dir() -> Path:
    """The emulator's host board layer (``firmware/host/``)."""
    return runtime_dir() / "host"


def boards_dir() -> Path:
    """The board files that ship with wncs (``boards/``)."""
    return _package_dir("boards")


def mpy_runtime_dir() -> Path:
    """The MicroPython runtime (``firmware/mpy/``): the modules a MicroPython project gets in ``lib/``."""
    return _package_dir("mpy")


def mpy_host_dir() -> Path:
    """The emulator's MicroPython host layer (``firmware/mpy/host/``: the ``machine`` shim and the driver)."""
    return mpy_runtime_dir() / "host"
