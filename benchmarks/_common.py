"""Shared by the benchmarks: one BLAS thread (import this before NumPy) and median timing."""

from __future__ import annotations

from replicate.environ import set_one_thread  # imports no NumPy

set_one_thread()

import statistics  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402


def median_seconds(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time of ``repeats`` calls of ``fn`` [s]."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)
