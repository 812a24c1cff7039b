"""The banded LU's 1-norm condition estimate on plain solves (``runtime.condition``): the same
estimate as LAPACK's ``dgbcon``, a lower bound of the exact norm, and singular systems refused."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sps
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import lapack

from dtmgen import SolveOptions
from dtmgen.runtime import SolveError, discretise, linear, uniform_grid
from dtmgen.runtime.condition import inverse_norm_1
from dtmgen.scene import load_scene


def banded_factors(A: np.ndarray, kl: int, ku: int):
    n = len(A)
    ab = np.zeros((2 * kl + ku + 1, n), order="F")
    for j in range(n):
        for i in range(max(0, j - ku), min(n, j + kl + 1)):
            ab[kl + ku + i - j, j] = A[i, j]
    lu, pivots, info = lapack.dgbtrf(ab, kl, ku)
    assert info == 0

    def solve(b, transpose):
        return lapack.dgbtrs(lu, kl, ku, b, pivots, trans=int(transpose))[0]

    return lu, pivots, solve


def random_banded(rng, n: int, kl: int, ku: int, scale: float = 1.0) -> np.ndarray:
    A = np.triu(np.tril(rng.standard_normal((n, n)), kl), -ku)
    A[np.arange(n), np.arange(n)] += scale  # a shift sets how well conditioned it is
    return A


@pytest.mark.parametrize(("n", "kl", "ku", "shift"), [(200, 5, 7, 4.0), (300, 12, 3, 1.0), (150, 9, 9, 0.2)])
def test_the_estimate_is_dgbcons(n, kl, ku, shift):
    A = random_banded(np.random.default_rng(n), n, kl, ku, shift)
    lu, pivots, solve = banded_factors(A, kl, ku)
    norm = np.abs(A).sum(axis=0).max()
    rcond, info = lapack.dgbcon(kl, ku, lu, pivots, norm)
    assert info == 0
    assert norm * inverse_norm_1(solve, n) == pytest.approx(1.0 / rcond, rel=1e-10)


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 40), st.integers(0, 2**32 - 1), st.floats(0.01, 10.0))
def test_the_estimate_is_a_lower_bound_within_a_few_times_the_norm(n, seed, shift):
    A = random_banded(np.random.default_rng(seed), n, 3, 3, shift)
    if np.linalg.cond(A, 1) > 1e10:
        return  # the bound itself would be rounding
    exact = np.abs(np.linalg.inv(A)).sum(axis=0).max()
    _, _, solve = banded_factors(A, 3, 3)
    estimate = inverse_norm_1(solve, n)
    assert estimate <= exact * (1 + 1e-10)
    assert estimate >= exact / 10  # Hager-Higham: usually exact, rarely off by more than 3


def test_a_diagonal_matrix_gets_its_exact_norm():
    d = np.array([3.0, -0.5, 8.0, 0.01, 2.0])
    assert inverse_norm_1(lambda b, transpose: b / d, len(d)) == pytest.approx(100.0, rel=1e-14)
    assert inverse_norm_1(lambda b, transpose: b / d[:1], 1) == pytest.approx(1 / 3)
    assert inverse_norm_1(lambda b, transpose: b, 0) == 0.0


def test_the_alternating_vector_catches_what_the_iteration_misses():
    inverse = np.array([[-0.147772, -1.489645, 1.384165], [1.083054, 0.0, 2.108288], [-0.348875, 0.0, -0.155873]])
    A = np.linalg.inv(inverse)
    lu, pivots, solve = banded_factors(A, 2, 2)
    norm = np.abs(A).sum(axis=0).max()
    rcond, _ = lapack.dgbcon(2, 2, lu, pivots, norm)
    alternating = 2 * np.abs(inverse @ [1.0, -1.5, 2.0]).sum() / 9  # Higham's extra vector (1, -1.5, 2)
    assert inverse_norm_1(solve, 3) == pytest.approx(alternating, rel=1e-12)
    assert inverse_norm_1(solve, 3) == pytest.approx(1 / (rcond * norm), rel=1e-12)
    assert alternating < np.abs(inverse).sum(axis=0).max()  # still a lower bound (exact: 3.648)


def test_a_solve_that_overflows_gives_an_infinite_estimate():
    calls = []

    def solve(b, transpose):
        calls.append(transpose)
        return np.full_like(b, np.inf) if len(calls) == 3 else b * 1e300  # the third solve overflows

    assert inverse_norm_1(solve, 10) == np.inf
    # NaN in a transposed solve only, which the estimates themselves never see
    assert inverse_norm_1(lambda b, transpose: np.full_like(b, np.nan) if transpose else b, 10) == np.inf


@pytest.mark.parametrize("work", [0, 10**18])  # the plain solves' estimate everywhere / dgbcon everywhere
def test_both_banded_estimates_agree_and_refuse_singular_systems(monkeypatch, work):
    monkeypatch.setattr(linear, "PLAIN_SOLVE_WORK", work)
    scene = load_scene("plate")
    d = discretise(scene, SolveOptions(method="ssph", order=2), nodes=uniform_grid(scene, counts=(16, 4)))
    ours = linear.solve_linear(d.matrix, d.rhs, "banded", fields=2, band_order=d.band_order)
    monkeypatch.setattr(linear, "PLAIN_SOLVE_WORK", 10**18 - work)
    other = linear.solve_linear(d.matrix, d.rhs, "banded", fields=2, band_order=d.band_order)
    assert ours.condition == pytest.approx(other.condition, rel=1e-10)
    monkeypatch.setattr(linear, "PLAIN_SOLVE_WORK", work)
    A = sps.eye(50).tolil()
    A[3, 3], A[4, 3] = 0.0, 1.0  # columns 3 and 4 equal: exactly singular
    with pytest.raises(SolveError, match="singular"):
        linear.solve_linear(A.tocsr(), np.ones(50), "banded")
    A = sps.eye(50).tolil()
    A[3, 4], A[4, 3], A[4, 4] = 1.0, 1.0, 1.0 + 1e-15  # rows 3 and 4 equal to rounding: cond ~ 4e15
    with pytest.raises(SolveError, match="singular to working precision"):
        linear.solve_linear(A.tocsr(), np.ones(50), "banded")


def test_a_singular_global_system_says_what_to_change():
    """The plate (0.2 high) at spacing 0.1 has three nodes across: its DTM-IV rows are singular. The
    refusal names the finer spacing (and the other changes) rather than only the conditions."""
    from dtmgen import solve

    with pytest.raises(SolveError, match=r"singular to working precision.*finer --spacing.*--order.*--rho"):
        solve("plate", SolveOptions(method="dtm4", order=4, spacing=0.1, estimate=False))
    assert solve("plate", SolveOptions(method="dtm4", order=4, spacing=1 / 15, estimate=False)).l2_error_percent < 1e-6
