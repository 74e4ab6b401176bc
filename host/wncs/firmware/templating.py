"""The Jinja2 environment every generated file is rendered with.

One place for the settings (strict undefined variables, kept trailing newlines, block trimming)
and the C filters, shared by the renderers (:mod:`wncs.firmware.render_c`, :mod:`wncs.firmware.render_mpy`) and :mod:`wncs.firmware.protocol`.
"""

from __future__ import annotations

from functools import lru_cache

from wncs.assets import templates_dir
from wncs.errors import WncsError

__all__ = ["TEMPLATES_DIR", "environment", "get_template", "c_int", "one_line", "c_comment", "c_string",
           "py_comment", "py_string", "ini_comment", "html_comment", "md_text"]

#: The top-level ``templates/`` folder.
TEMPLATES_DIR = templates_dir()


def c_int(v) -> str:
    """An integer as a C literal (``INT32_MIN`` written so that it is not an unsigned overflow)."""
    v = int(v)
    return f"({v + 1} - 1)" if v == -(1 << 31) else str(v)


def one_line(text, limit: int = 1000) -> str:
    """``text`` as one line of printable ASCII: control characters and anything else become a space, and a
    longer text is cut at ``limit`` characters (with ``...``)."""
    t = "".join(ch if 32 <= ord(ch) < 127 else " " for ch in str(text))
    return t if len(t) <= limit else t[: limit - 3] + "..."


def c_comment(text) -> str:
    """``text`` safe inside a C block comment: one line, and no ``*/`` or ``/*`` in it."""
    return one_line(text).replace("*/", "* /").replace("/*", "/ *")


def c_string(text) -> str:
    """``text`` as the body of a C string literal (between the quotes): backslashes, quotes and ``?`` (no
    trigraphs) escaped, one line."""
    return one_line(text).replace("\\", "\\\\").replace('"', '\\"').replace("?", "\\?")


def py_comment(text) -> str:
    """``text`` safe in a Python (or INI, ``#``) comment: one line."""
    return one_line(text)


def py_string(text) -> str:
    """``text`` as a Python string literal (quotes included), one line."""
    return repr(one_line(text))


def ini_comment(text) -> str:
    """``text`` safe in an INI comment line (``platformio.ini``'s ``;`` lines): one line, no section bracket
    at its start."""
    return one_line(text)


def html_comment(text) -> str:
    """``text`` safe inside an HTML comment (a README's first line): one line with no ``<`` or ``>``, so it
    can hold neither ``-->`` nor ``<!--`` (the only sequences that end or nest an HTML5 comment)."""
    return one_line(text).replace(">", ")").replace("<", "(")


def md_text(text) -> str:
    """``text`` as plain Markdown inline text: one line, no backquotes, no HTML."""
    return one_line(text).replace("`", "'").replace("<", "(").replace(">", ")")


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
    for f in (c_comment, c_string, py_comment, py_string, ini_comment, html_comment, md_text):
        env.filters[f.__name__] = f
    return env


def get_template(name: str):
    """The template ``name`` (a path under ``templates/``); a one-line :class:`WncsError` if it is missing."""
    try:
        return environment().get_template(name)
    except LookupError:  # jinja2.TemplateNotFound is a LookupError
        raise WncsError(f"template {name} not found under {TEMPLATES_DIR}: the wncs installation is incomplete; "
                        "reinstall wncs") from None
