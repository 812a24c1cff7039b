"""The direct solve's measures at small sizes: the 1-norm by a weighted bincount (up to
``NORM_BINCOUNT_ENTRIES``) is the sparse product's bit for bit, and the residual and backward error
from one product ``A x - b`` are the ones computed each on its own."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sps

from dtmgen import SolveOptions
from dtmgen.runtime import linear
from dtmgen.runtime.negligible import drop_negligible
from dtmgen.runtime.solver import discretise, equilibrate_rows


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


def test_a_solve_evaluates_each_parts_boundary_data_once_and_assembles_the_same_rows(monkeypatch):
    """The data checked for finiteness (runtime/finite.py) are the ones the rows take: one
    evaluation per part, and the system is the one assembled from data evaluated anew."""
    from dtmgen.runtime import assembly
    from dtmgen.runtime.solver import prepare

    options = SolveOptions(method="dtm4", order=4, spacing=0.5, kernel="rsgf", rho=4.0)
    module = prepare("poisson2d", options).module
    calls = []
    for part, function in list(module.BOUNDARY_DATA.items()):
        if function is not None:

            def counted(*args, _f=function, _p=part):
                calls.append(_p)
                return _f(*args)

            monkeypatch.setitem(module.BOUNDARY_DATA, part, counted)
    d = discretise("poisson2d", options)
    assert sorted(calls) == sorted(p for p, f in module.BOUNDARY_DATA.items() if f is not None)  # once each
    anew = assembly.assemble(d.module, d.basis, d.nodes, d.neighbours, d.fits, d.sources, d.scene.conditions_needed)
    assert len(calls) == 2 * len(set(calls))
    matrix, scale = equilibrate_rows(anew.matrix)
    drop_negligible(matrix)
    assert (abs(matrix - d.matrix) > 0).nnz == 0
    assert np.array_equal(anew.rhs * scale, d.rhs)
