"""The Jinja2 environment every generated file is rendered with.

One place for the settings (strict undefined variables, kept trailing newlines, block trimming)
and the C filters, shared by the renderers (:mod:`wncs.firmware.render_c`, :mod:`wncs.firmware.render_mpy`) and :mod:`wncs.firmware.protocol`.
"""

from __future__ import annotations

from functools import lru_cache

from wncs.assets import templates_dir
from wncs.errors import WncsError

__all__ = ["TEMPLATES_DIR", "environment", "get_template", "c_int"]

#: The top-level ``templates/`` folder.
TEMPLATES_DIR = templates_dir()


def c_int(v) -> str:
    """An integer as a C literal (``INT32_MIN`` written so that it is not an unsigned overflow)."""
    v = int(v)
    return f"({v + 1} - 1)" if v == -(1 << 31) else str(v)


@lru_cache(maxsize=1)
def environment():
    """The shared :class:`jinja2.Environment` (created once per process)."""
    # deferred: jinja2 adds 20-45 ms (measured) to `wncs --help`, which imports this module through
    # wncs.firmware.protocol (the log roles of `wncs monitor --role`) and renders nothing
    import jinja2

    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(TEMPLATES_DIR)),
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    env.filters["c_int"] = c_int
    return env


def get_template(name: str):
    """The template ``name`` (a path under ``templates/``); a one-line :class:`WncsError` if it is missing."""
    try:
        return environment().get_template(name)
    except LookupError:  # jinja2.TemplateNotFound is a LookupError
        raise WncsError(f"template {name} not found under {TEMPLATES_DIR}: the wncs installation is incomplete; "
                        "reinstall wncs") from None
