"""Benchmark: what a thousandth of the thesis's SSPH time leaves, laplace2d at 629 nodes.

Table 5.6 gives SSPH 1.68 s for laplace2d at 629 nodes; a thousandth is 1.68 ms. This times, in
isolation and best of 200, the compiled kernels no SSPH solve can skip at this size (the KD-tree
support query, the QR factorisations of the distinct local patterns, LAPACK's banded LU, solve and
condition estimate of the global system) and prints them beside the whole ``solve``, with the
number of Python-level function calls one solve makes.
"""

from __future__ import annotations

import cProfile
import pstats
import time

import numpy as np
from scipy.linalg import lapack
from scipy.spatial import cKDTree

from dtmgen.runtime import discretise, solve
from dtmgen.runtime.linear import _banded_form

THESIS_SSPH_S = 1.68  # Table 5.6, laplace2d, 629 nodes
OPTIONS = dict(method="ssph", order=2, spacing=0.25)


def best_ms(fn, repeats: int = 200) -> float:
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1e3 * min(times)


def main() -> None:
    d = discretise("laplace2d", **OPTIONS)
    points, radius = d.nodes.points, d.kernel.radius * d.h
    u, k, m, _ = d.fits.patterns.shape
    design = np.random.default_rng(0).random((u, m, k))
    permutation, kl, ku, band = _banded_form(d.matrix, None)
    lu, pivots, _ = lapack.dgbtrf(band.copy(order="F"), kl, ku)
    copy = best_ms(lambda: band.copy(order="F"))
    parts = {
        "KD-tree + pair query": best_ms(lambda: cKDTree(points).query_pairs(radius, output_type="ndarray")),
        f"QR of {u} patterns ({m} x {k})": best_ms(lambda: np.linalg.qr(design)),
        f"banded LU (n {d.matrix.shape[0]}, kl = ku = {kl})": best_ms(
            lambda: lapack.dgbtrf(band.copy(order="F"), kl, ku, overwrite_ab=1)
        )
        - copy,
        "banded solve": best_ms(lambda: lapack.dgbtrs(lu, kl, ku, d.rhs[permutation], pivots)),
        "condition estimate (gbcon)": best_ms(lambda: lapack.dgbcon(kl, ku, lu, pivots, 1.0)),
    }
    for name, ms in parts.items():
        print(f"{name:<40} {ms:7.3f} ms")
    floor = sum(parts.values())
    whole = min(solve("laplace2d", **OPTIONS).timings["total"] for _ in range(20)) * 1e3
    profile = cProfile.Profile()
    profile.enable()
    solve("laplace2d", **OPTIONS)
    profile.disable()
    calls = pstats.Stats(profile).total_calls
    print(f"{'sum of the compiled kernels':<40} {floor:7.3f} ms")
    print(f"{'whole solve (best of 20)':<40} {whole:7.3f} ms  ({calls} Python-level calls per solve)")
    budget = THESIS_SSPH_S * 1e3 / 1000  # ms
    print(f"thesis / 1000: {budget:.2f} ms; left for everything else: {budget - floor:.2f} ms")


if __name__ == "__main__":
    main()
