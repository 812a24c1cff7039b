"""The global solve of large systems: AMG built on the matrix's strong part, the stop at
stagnation, the infinity norm without a copy, 32-bit support indices and the assembly's runs."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sps

from dtmgen import SolveOptions
from dtmgen.runtime import SolveError, discretise, jittered_grid, linear
from dtmgen.runtime.neighbours import Neighbourhood, find_neighbours
from dtmgen.scene import load_scene


def test_the_strong_part_drops_weak_entries_into_the_diagonal_keeping_row_sums():
    A = sps.csr_matrix(
        np.array(
            [
                [4.0, -1.0, -0.01, 0.0],
                [-1.0, 4.0, -1.0, 0.02],
                [0.0, -0.5, 2.0, -0.5],
                [0.001, 0.0, -1.0, 3.0],
            ]
        )
    )
    S = linear.strong_part(A, theta=0.05).toarray()
    expected = np.array(
        [
            [3.99, -1.0, 0.0, 0.0],  # -0.01 < 0.05 x 1: into the diagonal
            [-1.0, 4.02, -1.0, 0.0],
            [0.0, -0.5, 2.0, -0.5],
            [0.0, 0.0, -1.0, 3.001],
        ]
    )
    assert np.allclose(S, expected, rtol=0, atol=1e-15)
    assert np.allclose(S.sum(axis=1), A.toarray().sum(axis=1))


def test_the_strong_part_of_a_row_without_its_diagonal_entry_gets_one():
    A = sps.csr_matrix(np.array([[0.0, -1.0, -0.001], [-1.0, 2.0, -1.0], [0.0, -1.0, 2.0]]))
    A.eliminate_zeros()  # row 0 stores no diagonal entry
    S = linear.strong_part(A, theta=0.05).toarray()
    assert S[0, 0] == pytest.approx(-0.001) and S[0, 2] == 0.0
    assert np.allclose(S.sum(axis=1), A.toarray().sum(axis=1))


def test_amg_on_the_strong_part_solves_the_whole_matrix_as_its_preconditioner():
    """GMRES runs on the whole matrix: the strong part only preconditions (a 46-entry row keeps
    its nearest 8 neighbours), and the solve reaches the tolerance in as few iterations."""
    d = discretise("poisson2d", SolveOptions(method="dtm3", order=2, nodes=4000))
    strong = linear.strong_part(d.matrix)
    assert strong.nnz < 0.3 * d.matrix.nnz
    solved = linear.solve_linear(d.matrix, d.rhs, "amg")
    assert solved.residual < 1e-9 and solved.iterations <= 15
    exact = linear.solve_linear(d.matrix, d.rhs, "superlu")
    assert np.max(np.abs(solved.values - exact.values)) < 1e-8 * np.max(np.abs(exact.values))


def test_the_stagnation_watch_stops_a_slow_solve_and_lets_a_fast_one_run():
    slow = linear.StagnationWatch(1e-10, 600)
    with pytest.raises(linear.Stagnation):
        for k in range(600):
            slow(0.99**k)  # 1e-10 needs 2300 iterations at this rate
    assert linear.STAGNATION_START <= slow.iterations < 100 and "too slowly" in slow.stopped
    fast = linear.StagnationWatch(1e-10, 600)
    for k in range(200):
        fast(0.89**k)  # 1e-10 after 200
    assert not fast.stopped
    broken = linear.StagnationWatch(1e-10, 600)
    with pytest.raises(linear.Stagnation):
        broken(np.nan)
    assert "not finite" in broken.stopped


def test_amg_gmres_that_will_not_converge_stops_early_and_says_why():
    rng = np.random.default_rng(0)
    A = (sps.random(3000, 3000, density=0.002, random_state=0) + sps.eye(3000)).tocsr()
    b = rng.normal(size=3000)
    with pytest.raises(SolveError, match=r"after (6|7|8|9)\d iterations \(its residual fell by .* too slowly"):
        linear.solve_linear(A, b, "amg")


@pytest.mark.slow
def test_auto_falls_back_at_stagnation_with_the_reason(monkeypatch):
    rng = np.random.default_rng(0)
    A = (sps.random(3000, 3000, density=0.002, random_state=0) + sps.eye(3000)).tocsr()
    b = rng.normal(size=3000)
    monkeypatch.setattr(linear, "DIRECT_LIMIT", 10)  # auto takes AMG-GMRES here
    result = linear.solve_linear(A, b, "auto")
    assert result.solver == "superlu" and "too slowly" in result.fallback
    assert np.allclose(A @ result.values, b)


def test_the_infinity_norm_needs_no_copy_and_counts_empty_rows():
    A = sps.random(200_000, 50, density=0.05, random_state=2, format="csr")
    A = sps.csr_matrix(sps.vstack([sps.csr_matrix((3, 50)), A, sps.csr_matrix((2, 50))]))
    assert linear._norm_inf(A) == pytest.approx(float(abs(A).sum(axis=1).max()), rel=1e-14)
    assert linear._norm_inf(sps.csr_matrix((5, 5))) == 0.0


def test_support_indices_are_32_bit_and_unchanged():
    scene = load_scene("poisson2d")
    nodes = jittered_grid(scene, 0.25, 0.2)
    nb = find_neighbours(nodes.points, 1.0)
    assert nb.index.dtype == np.int32
    wide = Neighbourhood(nb.index.astype(np.int64), nb.mask, nb.radius)
    assert wide.index.dtype == np.int32 and np.array_equal(wide.index, nb.index)


@pytest.mark.parametrize("jitter", [0.0, 0.2])
def test_the_assembly_copies_runs_of_rows_as_it_places_them_one_by_one(monkeypatch, jitter):
    from dtmgen.runtime import assembly

    d = discretise("poisson2d", SolveOptions(method="dtm4", order=4, spacing=0.125, jitter=jitter))
    args = (d.module, d.basis, d.nodes, d.neighbours, d.fits, d.sources, d.scene.conditions_needed)
    monkeypatch.setattr(assembly, "RUN_ROWS", 1)  # every chunk in runs
    runs = assembly.assemble(*args).matrix
    monkeypatch.setattr(assembly, "RUN_ROWS", 0)  # every entry at its own place
    places = assembly.assemble(*args).matrix
    assert np.array_equal(runs.indptr, places.indptr) and np.array_equal(runs.indices, places.indices)
    assert np.array_equal(runs.data, places.data)


def test_fits_with_wide_supports_run_in_smaller_blocks_and_give_the_same_system(monkeypatch):
    """A block's per-node arrays are kept near BLOCK_BYTES: 3D order 6 (515 neighbours of 84
    monomials) takes a few hundred nodes a block, 2D order 2 the usual CHUNK; blocks change
    nothing but the rounding of each block's pattern representatives."""
    from dtmgen.runtime import local

    assert local.block_size(47, 6, 5, 1) == local.CHUNK
    assert 100 < local.block_size(515, 84, 49, 1) < 400
    assert local.block_size(10**6, 10**3, 10**3, 1) == local.MIN_BLOCK
    monkeypatch.setattr(local, "BLOCK_BYTES", 10**15)
    whole = discretise("poisson3d", SolveOptions(method="dtm4", order=4, nodes=343))
    monkeypatch.setattr(local, "BLOCK_BYTES", 2**20)  # blocks of 64 nodes here
    assert local.block_size(whole.neighbours.index.shape[1], 35, 25, 1) < 343
    blocks = discretise("poisson3d", SolveOptions(method="dtm4", order=4, nodes=343))
    assert np.array_equal(whole.matrix.indptr, blocks.matrix.indptr)
    assert np.array_equal(whole.matrix.indices, blocks.matrix.indices)
    np.testing.assert_allclose(blocks.matrix.data, whole.matrix.data, rtol=0, atol=1e-12)
    np.testing.assert_allclose(blocks.rhs, whole.rhs, rtol=0, atol=1e-12 * np.abs(whole.rhs).max())
