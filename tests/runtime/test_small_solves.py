"""The direct solve's measures at small sizes: the 1-norm by a weighted bincount (below
``NORM_BINCOUNT_ENTRIES``) is the sparse product's bit for bit, and the residual and backward error
from one product ``A x - b`` are the ones computed each on its own."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sps

from dtmgen import SolveOptions
from dtmgen.runtime import linear
from dtmgen.runtime.solver import discretise


@pytest.fixture(scope="module")
def system():
    d = discretise("poisson2d", SolveOptions(method="dtm4", order=6, spacing=0.5, kernel="rsgf", rho=5.0))
    return d


def test_norm_1_by_bincount_is_the_sparse_products_bit_for_bit(system, monkeypatch):
    matrix = system.matrix
    small = linear.norm_1(matrix)
    monkeypatch.setattr(linear, "NORM_BINCOUNT_ENTRIES", 0)  # the sparse product A^T 1
    assert linear.norm_1(matrix) == small
    assert small == pytest.approx(np.abs(matrix.toarray()).sum(axis=0).max(), rel=1e-15)


@pytest.mark.parametrize("seed", range(3))
def test_norm_1_paths_agree_on_random_matrices_with_empty_columns(seed, monkeypatch):
    matrix = sps.random(300, 280, density=0.02, random_state=seed, format="csr") - 0.5 * sps.eye(300, 280, format="csr")
    small = linear.norm_1(matrix)
    monkeypatch.setattr(linear, "NORM_BINCOUNT_ENTRIES", 0)
    assert linear.norm_1(matrix) == small


def test_direct_solve_measures_from_one_product_are_the_separate_ones(system):
    solved = linear.solve_linear(system.matrix, system.rhs, "direct", band_order=system.band_order)
    x = solved.values
    assert solved.residual == linear._residual(system.matrix, x, system.rhs)
    assert solved.backward_error == linear.backward_error(system.matrix, x, system.rhs)
    assert solved.backward_error < 1e-14
    # the banded LU and SuperLU give the same solution to rounding
    other = linear.solve_linear(system.matrix, system.rhs, "superlu")
    assert np.max(np.abs(other.values - x)) <= 1e-12 * np.max(np.abs(x))
