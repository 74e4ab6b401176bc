"""The C header of the variant registry, ``wncs_variants.h``.

:func:`render_c` renders :func:`wncs.registry.c_defines` (ring sizes, the Q12 duty scale, the model
full scale, the delay-table length, the ids of the delay models and anti-windup modes) through
``templates/runtime/wncs_variants.h.j2``, the way :mod:`wncs.firmware.protocol` renders the link
protocol. Every generated project carries it in ``lib/wncs/``, and the runtime's headers
(``firmware/wncs_rtt.h``, ``wncs_smith.h``, ``wncs_pi.h``) include it: the C has no copy of its own.
"""

from __future__ import annotations

from wncs.fileio import atomic_write_text
from wncs.firmware.templating import get_template
from wncs.registry import c_defines

__all__ = ["HEADER", "render_c", "write_c"]

#: File name of the generated header (``lib/wncs/`` of a project).
HEADER = "wncs_variants.h"


def render_c() -> str:
    """The text of ``wncs_variants.h`` (C99, defines only)."""
    rows = c_defines()
    pad = max(len(n) + len(v) for n, v, _ in rows) + 2
    return get_template("runtime/wncs_variants.h.j2").render(defines=rows, pad=pad)


def write_c(path) -> bool:
    """Write :func:`render_c` to ``path`` atomically; True if the file changed."""
    return atomic_write_text(path, render_c())
