"""Timing helpers shared by the benchmark scripts (run as ``python benchmarks/NAME.py``, so this
directory is on the path): best-of-n wall times, and a reference of this machine's speed at the
moment of a run, which on this virtual machine varies by up to 1.8x within minutes (a fixed
pure-Python loop took 0.65 ms before a two-minute benchmark and 1.15 ms after it, eighth session):
millisecond tables are comparable only beside their reference figures."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from threadpoolctl import threadpool_limits


def best_ms(fn: Callable[[], object], repeats: int = 50) -> float:
    """The least wall time of ``repeats`` calls of ``fn`` after one warm-up call, in ms."""
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1e3 * min(times)


def machine_speed() -> str:
    """Best of 50 of two fixed workloads: a pure-Python loop (the interpreter's speed, which the
    small solves follow) and a 400 x 400 matrix product on one BLAS thread (the kernels'); in a
    quiet spell of this machine 0.65 and 1.9 ms (eighth session)."""
    matrix = np.random.default_rng(0).random((400, 400))
    with threadpool_limits(1):
        product = best_ms(lambda: matrix @ matrix)
    loop = best_ms(lambda: sum(i * i for i in range(20_000)))
    return f"machine speed now: Python loop {loop:.2f} ms, 400 x 400 product {product:.2f} ms"
