"""Benchmark: the two direct solvers on dtmgen's global systems, side by side in one run.

For each case, the row-equilibrated global matrix is solved (factorisation, solve and 1-norm
condition estimate, all of ``solve_linear``) with SuperLU (minimum degree on A^T + A) and with
LAPACK's banded LU in the order the solve uses (a uniform grid's own band order, else reverse
Cuthill-McKee); prints that band, its storage, both times (best of three), the ratio and both
residuals. ``solve_linear(..., "direct")`` takes the banded LU when its band fits in
``BAND_LIMIT_BYTES`` and is dense enough; this benchmark is where those limits come from.
"""

from __future__ import annotations

import time

import numpy as np

from dtmgen.runtime import discretise, jittered_grid, uniform_grid
from dtmgen.runtime.linear import (
    BAND_LIMIT_BYTES,
    BAND_MIN_DENSITY,
    FORCED_BAND_LIMIT_BYTES,
    _banded_form,
    _unknown_order,
    solve_linear,
)
from dtmgen.scene import load_scene


def cases():
    plate, poisson2d, poisson3d = (load_scene(name) for name in ("plate", "poisson2d", "poisson3d"))
    for method, order in (("ssph", 2), ("dtm3", 2), ("dtm4", 4)):
        for nodes in (None, 5_000, 15_000, 40_000):
            extra = {"spacing": 0.25} if nodes is None else {"nodes": nodes}
            yield f"poisson2d {method} p={order}", dict(scene="poisson2d", method=method, order=order, **extra)
    yield "laplace2d dtm1 p=3", dict(scene="laplace2d", method="dtm1", order=3, terms=6, spacing=0.25)
    for nodes in (None, 3_000):  # DTM-II: two-hop stencils
        extra = {"spacing": 0.25} if nodes is None else {"nodes": nodes}
        yield "poisson2d dtm2 p=2", dict(scene="poisson2d", method="dtm2", order=2, **extra)
    for method in ("ssph", "dtm2", "dtm3"):
        for counts in ((31, 7), (61, 13)):
            yield (
                f"plate {method} p=2",
                dict(scene=plate, method=method, order=2, nodes=uniform_grid(plate, counts=counts)),
            )
    yield "poisson2d dtm3 p=2", dict(scene="poisson2d", method="dtm3", order=2, nodes=25_000)
    yield "poisson2d dtm3 rho=3", dict(scene="poisson2d", method="dtm3", order=2, nodes=49_000, parameter=3.0)
    for spacing in (0.049, 0.03):  # jittered nodes: RCM's band; SuperLU's fill grows fast here
        yield (
            "poisson2d dtm3 jitter",
            dict(scene=poisson2d, method="dtm3", order=2, nodes=jittered_grid(poisson2d, spacing, 0.2)),
        )
    for nodes in (1_000, 8_000, 15_000):
        yield "poisson3d dtm4 p=2", dict(scene="poisson3d", method="dtm4", order=2, nodes=nodes, parameter=2.5)
    yield (
        "poisson3d dtm4 jitter",
        dict(scene=poisson3d, method="dtm4", order=2, nodes=jittered_grid(poisson3d, 1 / 9, 0.2), parameter=2.5),
    )


def best_of(solver: str, d, repeats: int):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        result = solve_linear(d.matrix, d.rhs, solver, fields=d.basis.fields, band_order=d.band_order)
        times.append(time.perf_counter() - start)
    return min(times), result


def main() -> None:
    print(f"band limit {BAND_LIMIT_BYTES / 2**20:.0f} MiB, least band density {BAND_MIN_DENSITY}")
    print(
        f"{'case':<20} {'unknowns':>8} {'nnz':>9} {'band kl':>7} {'band MiB':>8} {'density':>7} | {'superlu ms':>10} "
        f"{'banded ms':>9} {'ratio':>6} | {'res superlu':>11} {'res banded':>10} | direct picks"
    )
    for label, kwargs in cases():
        d = discretise(**kwargs)
        A, b = d.matrix, d.rhs
        repeats = 3 if A.shape[0] < 20_000 else 1
        _, kl, ku, _ = _banded_form(A, None, _unknown_order(d.band_order, d.basis.fields))
        mib = (2 * kl + ku + 1) * A.shape[0] * 8 / 2**20
        density = A.nnz / (A.shape[0] * (kl + ku + 1))
        t_super, r_super = best_of("superlu", d, repeats)
        if mib <= FORCED_BAND_LIMIT_BYTES / 2**20:  # wider bands: refused even when forced
            t_band, r_band = best_of("banded", d, repeats)
            band_cells = f"{t_band * 1e3:>9.1f} {t_super / t_band:>6.2f}"
            res_band = f"{r_band.residual:>10.1e}"
        else:
            band_cells, res_band = f"{'-':>9} {'-':>6}", f"{'-':>10}"
        direct = solve_linear(A, b, "direct", fields=d.basis.fields, band_order=d.band_order)
        picks = direct.solver
        print(
            f"{label:<20} {A.shape[0]:>8} {A.nnz:>9} {kl:>7} {mib:>8.1f} {density:>7.3f} | "
            f"{t_super * 1e3:>10.1f} {band_cells} | "
            f"{r_super.residual:>11.1e} {res_band} | {picks}"
        )
        scale = np.abs(r_super.values).max()
        np.testing.assert_allclose(direct.values, r_super.values, rtol=0, atol=1e-8 * scale)


if __name__ == "__main__":
    main()
