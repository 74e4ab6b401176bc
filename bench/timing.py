"""Timing helper shared by the bench scripts."""

import time

__all__ = ["best"]


def best(fn, n=5):
    """The shortest of ``n`` wall-clock runs of ``fn()``, in seconds (the least disturbed one)."""
    out = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return min(out)
