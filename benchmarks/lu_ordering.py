"""Benchmark: SuperLU column orderings on dtmgen's global systems, side by side in one run.

For poisson2d (629 nodes up to 5 x 10^4 unknowns; DTM-II up to 3000), plate (793 nodes) and poisson3d, factors the
row-equilibrated global matrix with SuperLU's default ordering (COLAMD) and with minimum degree
on A^T + A (what ``solve_linear`` uses when it takes SuperLU; narrow bands go to LAPACK's banded LU,
benchmarks/direct_solvers.py), and prints factor time, fill and residual of each.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse.linalg as spla

from dtmgen.runtime import discretise, uniform_grid
from dtmgen.scene import load_scene

ORDERINGS = ("COLAMD", "MMD_AT_PLUS_A")


def cases():
    plate = load_scene("plate")
    for method, order in (("ssph", 2), ("dtm3", 2), ("dtm4", 4)):
        for nodes in (None, 5_000, 20_000, 50_000):
            extra = {"spacing": 0.25} if nodes is None else {"nodes": nodes}
            yield f"poisson2d {method} p={order}", dict(scene="poisson2d", method=method, order=order, **extra)
    for nodes in (None, 3_000):  # DTM-II: two-hop stencils
        extra = {"spacing": 0.25} if nodes is None else {"nodes": nodes}
        yield "poisson2d dtm2 p=2", dict(scene="poisson2d", method="dtm2", order=2, **extra)
    for method in ("ssph", "dtm2", "dtm3"):
        yield (
            f"plate {method} p=2",
            dict(scene=plate, method=method, order=2, nodes=uniform_grid(plate, counts=(61, 13))),
        )
    yield "poisson3d dtm4 p=2", dict(scene="poisson3d", method="dtm4", order=2, nodes=8_000, parameter=2.5)


def main() -> None:
    print(f"{'case':<22} {'unknowns':>8} {'nnz':>9} | " + " | ".join(f"{o:>28}" for o in ORDERINGS) + " | speed-up")
    for label, kwargs in cases():
        d = discretise(**kwargs)
        A = d.matrix.tocsc()
        cells, times = [], []
        for ordering in ORDERINGS:
            best = np.inf
            for _ in range(3 if A.shape[0] < 10_000 else 1):
                start = time.perf_counter()
                lu = spla.splu(A, permc_spec=ordering)
                best = min(best, time.perf_counter() - start)
            x = lu.solve(d.rhs)
            residual = np.linalg.norm(A @ x - d.rhs) / np.linalg.norm(d.rhs)
            fill = (lu.L.nnz + lu.U.nnz) / A.nnz
            times.append(best)
            cells.append(f"{best * 1e3:8.1f} ms fill {fill:4.1f} r {residual:7.1e}")
        print(f"{label:<22} {A.shape[0]:>8} {A.nnz:>9} | " + " | ".join(cells) + f" | {times[0] / times[1]:6.2f}")


if __name__ == "__main__":
    main()
