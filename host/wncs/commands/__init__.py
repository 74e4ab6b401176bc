"""Sub-commands of the ``wncs`` CLI, one module each (see :mod:`wncs.cli`)."""

import argparse

__all__ = ["positive_int"]


def positive_int(v: str) -> int:
    """An argparse type: a whole number > 0 (``--baud``, ``--slots``), else one usage error naming the value."""
    try:
        x = int(v)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer > 0 (got {v!r})") from None
    if x <= 0:
        raise argparse.ArgumentTypeError(f"must be an integer > 0 (got {v!r})")
    return x
