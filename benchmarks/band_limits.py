"""Benchmark: the two direct solvers on systems whose band is past the fifth session's 256 MiB
limit and within the memory bound of 2 GiB: wide stencils (DTM-II's two-hop rows, SSPH at rho =
6) and ordinary ones (2D grids, jittered 2D nodes, 3D grids).

For each case the row-equilibrated global matrix is solved by ``solve_linear`` with the banded LU
forced and with SuperLU forced (factorisation, solve and condition estimate each), once; prints the
entries per row and field, the band (grid order or reverse Cuthill-McKee), both times and what
``direct`` picks. The jittered DTM-II case at 2.3 x 10^4 unknowns takes SuperLU about three
minutes.
"""

from __future__ import annotations

import time

from timing import machine_speed

from dtmgen.runtime import discretise, jittered_grid
from dtmgen.runtime.linear import BAND_LIMIT_BYTES, BAND_MIN_DENSITY, _banded_form, _unknown_order, solve_linear
from dtmgen.scene import load_scene


def cases():
    poisson2d, poisson3d = load_scene("poisson2d"), load_scene("poisson3d")
    for spacing in (0.08, 0.04):  # wide: two-hop rows
        nodes = jittered_grid(poisson2d, spacing, 0.3)
        yield "poisson2d dtm2 jitter", dict(scene=poisson2d, method="dtm2", order=2, nodes=nodes)
    yield "poisson2d dtm2 grid", dict(scene=poisson2d, method="dtm2", order=2, nodes=40_000)
    for nodes in (20_000, 40_000):  # wide: a larger support
        yield "poisson2d ssph rho=6", dict(scene=poisson2d, method="ssph", order=2, nodes=nodes, parameter=6.0)
    yield "poisson2d dtm3 grid", dict(scene=poisson2d, method="dtm3", order=2, nodes=40_000)
    yield "poisson2d dtm3 rho=3", dict(scene=poisson2d, method="dtm3", order=2, nodes=49_000, parameter=3.0)
    yield "poisson2d ssph grid", dict(scene=poisson2d, method="ssph", order=2, nodes=49_000)
    nodes = jittered_grid(poisson2d, 0.03, 0.2)
    yield "poisson2d dtm3 jitter", dict(scene=poisson2d, method="dtm3", order=2, nodes=nodes)
    for nodes in (15_000, 27_000):
        yield "poisson3d dtm4 grid", dict(scene=poisson3d, method="dtm4", order=2, nodes=nodes, parameter=2.5)


def timed(solver: str, d) -> float:
    start = time.perf_counter()
    solve_linear(d.matrix, d.rhs, solver, fields=d.basis.fields, family=d.family, band_order=d.band_order)
    return time.perf_counter() - start


def main() -> None:
    print(machine_speed())
    print(f"band limit {BAND_LIMIT_BYTES / 2**20:.0f} MiB, least band density {BAND_MIN_DENSITY}")
    print(
        f"{'case':<24} {'unknowns':>8} {'per row':>7} {'band kl':>7} {'band MiB':>8} | {'banded s':>8} "
        f"{'superlu s':>9} {'ratio':>6} | direct picks"
    )
    for label, kwargs in cases():
        d = discretise(**kwargs)
        A, fields = d.matrix, d.basis.fields
        _, kl, ku, band = _banded_form(A, None, _unknown_order(d.band_order, fields))
        mib = band.nbytes / 2**20
        del band
        t_band, t_super = timed("banded", d), timed("superlu", d)
        picks = "banded" if _banded_form(A, BAND_LIMIT_BYTES, _unknown_order(d.band_order, fields)) else "superlu"
        print(
            f"{label:<24} {A.shape[0]:>8} {A.nnz / A.shape[0] / fields:>7.1f} {kl:>7} {mib:>8.0f} | "
            f"{t_band:>8.2f} {t_super:>9.2f} {t_super / t_band:>6.2f} | {picks}",
            flush=True,
        )
    print(machine_speed())


if __name__ == "__main__":
    main()
