"""Benchmark: whole solves with BLAS on one thread (``serial_blas``, the default since the sixth
session) against BLAS on its own threads (numpy's and SciPy's OpenBLAS, one per core), alternated
in one process on the same node sets, best of several runs each.

On two cores the BLAS threads gain nothing on dtmgen's many small batched products, and idle ones
spinning for work take the cores its own thread blocks need; only a large banded LU (more than
``linear.BLAS_THREADED_WORK`` multiply-adds) gets the threads back, and this shows the cases on
either side of that line.
"""

from __future__ import annotations

import time

from cases import thesis_sized

from dtmgen.runtime import linear, solve, threads

REPEATS = 7


def cases():
    yield from thesis_sized()
    yield "poisson2d dtm3 o2, 10^4", "poisson2d", dict(method="dtm3", order=2, nodes=10_000)
    yield "poisson2d dtm3 o2, 2x10^4", "poisson2d", dict(method="dtm3", order=2, nodes=20_000)
    yield "poisson3d dtm3 o2, 8000", "poisson3d", dict(method="dtm3", order=2, nodes=8000)
    yield "poisson2d dtm4 o2, 10^5 (AMG)", "poisson2d", dict(method="dtm4", order=2, nodes=100_000, parameter=3.0)


def best(scene, opts, repeats: int) -> tuple[float, str]:
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = solve(scene, **opts)
        times.append(time.perf_counter() - start)
    return min(times), result.extra["solver"]


def main() -> None:
    print(f"{'case':<32} {'solver':<8} {'one BLAS thread':>16} {'BLAS threads':>13} {'ratio':>6}")
    for name, scene, opts in cases():
        solve(scene, **opts)  # the module, kernels and first-touch costs
        repeats = REPEATS if "10^5" not in name else 3
        serial = threaded = float("inf")
        for _ in range(2):  # alternated twice: drift on the machine hits both
            threads.SERIAL_BLAS = True
            s, solver = best(scene, opts, repeats)
            threads.SERIAL_BLAS = False
            t, _ = best(scene, opts, repeats)
            serial, threaded = min(serial, s), min(threaded, t)
        threads.SERIAL_BLAS = True
        print(f"{name:<32} {solver:<8} {1e3 * serial:>13.1f} ms {1e3 * threaded:>10.1f} ms {threaded / serial:>6.2f}")
    print(f"(banded LUs of more than {linear.BLAS_THREADED_WORK:.0e} multiply-adds run threaded under both)")


if __name__ == "__main__":
    main()
