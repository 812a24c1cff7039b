"""Benchmark: the banded LU's 1-norm condition estimate, LAPACK's ``dgbcon`` against
``condition.inverse_norm_1`` on ``dgbtrs`` (the same algorithm, dlacn2, on plain solves), on the
matrices of real discretisations in the grid's band order, BLAS on one thread (as in ``solve``).

Prints the factorisation, one solve, both estimates' times and the estimates themselves (equal
wherever ``dgbcon``'s scaled solves needed no scaling, which is every well-posed system here).
"""

from __future__ import annotations

import numpy as np
from cases import thesis_sized
from scipy.linalg import lapack
from threadpoolctl import threadpool_limits
from timing import best_ms

from dtmgen.runtime import discretise
from dtmgen.runtime.condition import inverse_norm_1
from dtmgen.runtime.linear import _banded_form, _norm_1, _unknown_order


def cases():
    yield from thesis_sized()
    yield "poisson2d dtm3, 10^4", "poisson2d", dict(method="dtm3", order=2, nodes=10_000)
    yield "poisson2d dtm3, 2x10^4", "poisson2d", dict(method="dtm3", order=2, nodes=20_000)


def main() -> None:
    print(
        f"{'case':<24} {'n':>6} {'kl':>4} | {'gbtrf ms':>9} {'gbtrs ms':>9} {'gbcon ms':>9} {'ours ms':>8} "
        f"{'gbcon/ours':>10} | {'cond (gbcon)':>12} {'cond (ours)':>12}"
    )
    with threadpool_limits(1, user_api="blas"):
        for label, scene, opts in cases():
            d = discretise(scene, **opts)
            matrix = d.matrix
            n = matrix.shape[0]
            fields = n // d.nodes.count
            order = None if d.band_order is None else _unknown_order(d.band_order, fields)
            _, kl, ku, band = _banded_form(matrix, None, order)
            repeats = 20 if n < 5000 else 5
            t_trf = best_ms(lambda: lapack.dgbtrf(band.copy(order="F"), kl, ku, overwrite_ab=1), repeats)  # noqa: B023
            t_trf -= best_ms(lambda: band.copy(order="F"), repeats)  # noqa: B023
            lu, pivots, _ = lapack.dgbtrf(band.copy(order="F"), kl, ku, overwrite_ab=1)
            rhs = np.ones(n)
            norm = _norm_1(matrix)

            def solve(b, transpose):
                return lapack.dgbtrs(lu, kl, ku, b, pivots, trans=int(transpose))[0]  # noqa: B023

            t_trs = best_ms(lambda: solve(rhs, False), repeats)  # noqa: B023
            t_con = best_ms(lambda: lapack.dgbcon(kl, ku, lu, pivots, norm), repeats)  # noqa: B023
            t_ours = best_ms(lambda: inverse_norm_1(solve, n), repeats)  # noqa: B023
            rcond, _ = lapack.dgbcon(kl, ku, lu, pivots, norm)
            ours = norm * inverse_norm_1(solve, n)
            print(
                f"{label:<24} {n:>6} {kl:>4} | {t_trf:>9.2f} {t_trs:>9.2f} {t_con:>9.2f} {t_ours:>8.2f} "
                f"{t_con / t_ours:>10.2f} | {1 / rcond:>12.6g} {ours:>12.6g}",
                flush=True,
            )


if __name__ == "__main__":
    main()
