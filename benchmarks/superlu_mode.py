"""Benchmark: SuperLU with the runtime's ordering (minimum degree on ``A^T + A``) in its default and
its symmetric mode (``SUPERLU_OPTIONS``), on the same matrices in one run.

Factorisation and one solve, best of two below 2 x 10^4 unknowns (one run above); the fill
(``nnz(L + U) / nnz(A)``) and the relative residual of each.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse.linalg as spla

from dtmgen.runtime import discretise, jittered_grid, uniform_grid
from dtmgen.runtime.linear import SUPERLU_OPTIONS
from dtmgen.scene import load_scene


def cases():
    poisson2d, plate, poisson3d = (load_scene(name) for name in ("poisson2d", "plate", "poisson3d"))
    yield "poisson2d ssph 629", dict(scene=poisson2d, method="ssph", order=2, spacing=0.25)
    yield "poisson2d dtm3 1.5e4", dict(scene=poisson2d, method="dtm3", order=2, nodes=15_000)
    yield "poisson2d ssph 4e4", dict(scene=poisson2d, method="ssph", order=2, nodes=40_000)
    yield "poisson2d dtm3 rho3 4.9e4", dict(scene=poisson2d, method="dtm3", order=2, nodes=49_000, parameter=3.0)
    grid = uniform_grid(plate, counts=(61, 13))
    yield "plate dtm2 793", dict(scene=plate, method="dtm2", order=2, nodes=grid)
    yield "plate ssph 793", dict(scene=plate, method="ssph", order=2, nodes=grid)
    for spacing in (0.049, 0.03):
        nodes = jittered_grid(poisson2d, spacing, 0.2)
        yield f"jittered dtm3 {nodes.count}", dict(scene=poisson2d, method="dtm3", order=2, nodes=nodes)
    nodes = jittered_grid(poisson2d, 0.049, 0.2)
    yield f"jittered ssph {nodes.count}", dict(scene=poisson2d, method="ssph", order=2, nodes=nodes)
    yield "poisson3d dtm4 8000", dict(scene=poisson3d, method="dtm4", order=2, nodes=8_000, parameter=2.5)


def factor_and_solve(A, b, options):
    start = time.perf_counter()
    lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", options=options)
    x = lu.solve(b)
    seconds = time.perf_counter() - start
    return seconds, (lu.L.nnz + lu.U.nnz) / A.nnz, float(np.linalg.norm(A @ x - b) / np.linalg.norm(b))


def main() -> None:
    print(f"{'case':<26} {'unknowns':>8} | {'default ms':>10} {'fill':>5} {'residual':>8} | ", end="")
    print(f"{'symmetric ms':>12} {'fill':>5} {'residual':>8} | {'ratio':>5}")
    for label, kwargs in cases():
        d = discretise(**kwargs)
        A, b = d.matrix.tocsc(), d.rhs
        repeats = 2 if A.shape[0] < 20_000 else 1
        best = {}
        for _ in range(repeats):
            for name, options in (("default", {}), ("symmetric", SUPERLU_OPTIONS)):
                run = factor_and_solve(A, b, options)
                if name not in best or run[0] < best[name][0]:
                    best[name] = run
        (t0, f0, r0), (t1, f1, r1) = best["default"], best["symmetric"]
        print(
            f"{label:<26} {A.shape[0]:>8} | {t0 * 1e3:>10.1f} {f0:>5.1f} {r0:>8.1e} | "
            f"{t1 * 1e3:>12.1f} {f1:>5.1f} {r1:>8.1e} | {t0 / t1:>5.2f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
