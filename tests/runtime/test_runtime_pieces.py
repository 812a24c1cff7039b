"""Runtime building blocks: kernels, node sets, neighbours."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dtmgen import SolveOptions, load_scene
from dtmgen.runtime import Kernel, KernelError, NodeError, classify, jittered_grid, quasi_random, uniform_grid
from dtmgen.runtime.kernels import KERNELS
from dtmgen.runtime.neighbours import find_neighbours
from dtmgen.runtime.nodes import grid_counts


@pytest.mark.parametrize("name", ["rsgf", "wendland-c6", "revised-gauss-iii", "quartic-spline", "wu-c4"])
@pytest.mark.parametrize("derivative", [(1, 0), (0, 1), (2, 0), (1, 1), (0, 2)])
def test_kernel_derivatives_match_finite_differences(name, derivative):
    k = Kernel.make(name, 4.0 if KERNELS[name].parameter == "rho" else 2.0)
    rng = np.random.default_rng(3)
    X = rng.uniform(-1.2, 1.2, size=(20, 2))
    step = 1e-4
    e = [np.array([step, 0.0]), np.array([0.0, step])]
    # central differences of the next lower derivative
    axis = 0 if derivative[0] else 1
    lower = tuple(d - (i == axis) for i, d in enumerate(derivative))
    fd = (k(X + e[axis], lower) - k(X - e[axis], lower)) / (2 * step)
    assert np.allclose(k(X, derivative), fd, rtol=1e-5, atol=1e-6)


def test_kernels_vanish_outside_their_support_and_peak_at_the_node():
    for name in KERNELS:
        k = Kernel.make(name)
        r = k.radius
        values = k(np.array([[0.0], [0.5 * r], [1.01 * r]]))
        assert values[0] > values[1] > 0 and values[2] == 0, name


def test_kinked_kernels_refuse_derivatives_and_c2_kernels_give_symmetric_values():
    for name in ("linear", "quadratic"):
        with pytest.raises(KernelError, match="no continuous first derivative"):
            Kernel.make(name)(np.zeros((1, 2)), (1, 0))
        assert Kernel.make(name)(np.zeros((1, 2)))[0] > 0  # the weight itself is fine (SSPH)
    third = Kernel.make("wendland-c2", 2.0)(np.array([[0.0, 0.0], [0.3, 0.1]]), (3, 0))
    assert third[0] == 0.0 and third[1] != 0.0
    with pytest.raises(KernelError, match="unknown kernel"):
        Kernel.make("gaussian-ish")


def test_grid_counts_follow_the_issue_rules():
    assert grid_counts(load_scene("plate"), spacing=1 / 15) == (16, 4)
    assert grid_counts(load_scene("laplace2d"), spacing=0.25) == (17, 37)
    assert uniform_grid(load_scene("laplace2d"), nodes=171).count == 171
    assert uniform_grid(load_scene("bvp1d"), nodes=20).count == 20


def test_corner_nodes_follow_the_override_order():
    scene = load_scene("laplace2d")  # top (T = 100) first, then left/right/bottom (T = 0)
    nodes = uniform_grid(scene, spacing=1.0)
    corner = np.flatnonzero(np.all(nodes.points == [0.0, 9.0], axis=1))[0]
    assert nodes.parts[nodes.part[corner]] == "left"
    assert np.allclose(nodes.normals[corner], [-1, 0])
    middle = np.flatnonzero(np.all(nodes.points == [2.0, 9.0], axis=1))[0]
    assert nodes.parts[nodes.part[middle]] == "top" and np.allclose(nodes.normals[middle], [0, 1])


@pytest.mark.parametrize("scene_name", ["poisson2d", "poisson3d", "bvp1d"])
def test_uniform_grids_skip_the_coincidence_search_because_they_have_none(scene_name, monkeypatch):
    from dtmgen.runtime.nodes import grid as nodes_module  # where uniform_grid looks classify up

    scene = load_scene(scene_name)
    calls = []
    real_classify = nodes_module.classify
    monkeypatch.setattr(nodes_module, "classify", lambda *a, **k: calls.append(k) or real_classify(*a, **k))
    grid = nodes_module.uniform_grid(scene, nodes=3000)
    assert [k["distinct"] for k in calls] == [True]
    from scipy.spatial import cKDTree

    assert not cKDTree(grid.points).query_pairs(1e-9 * grid.spacing)  # the shortcut's claim, checked


def test_bad_node_sets_are_refused():
    scene = load_scene("poisson2d")
    with pytest.raises(NodeError, match="coincide"):
        classify(scene, np.array([[0.0, 0.0], [1.0, 1.0], [1.0, 1.0]]), 1.0)
    with pytest.raises(NodeError, match="outside the domain"):
        classify(scene, np.array([[0.0, 0.0], [5.0, 1.0]]), 1.0)
    with pytest.raises(NodeError, match="non-finite"):
        classify(scene, np.array([[0.0, 0.0], [np.nan, 1.0]]), 1.0)
    with pytest.raises(NodeError, match="jitter"):
        jittered_grid(scene, 0.5, 0.7)


def test_scattered_node_sets_keep_boundary_and_fill_interior():
    scene = load_scene("poisson2d")
    for nodes in (jittered_grid(scene, 0.5, 0.3, seed=1), quasi_random(scene, 0.5, seed=2)):
        assert (nodes.part >= 0).sum() == (uniform_grid(scene, spacing=0.5).part >= 0).sum()
        inner = nodes.points[nodes.part < 0]
        assert inner.min() > 0 and inner[:, 0].max() < 4 and inner[:, 1].max() < 9


def test_neighbours_match_brute_force_and_start_with_the_node():
    pts = np.random.default_rng(0).uniform(size=(200, 2))
    nb = find_neighbours(pts, 0.15)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    assert np.array_equal(nb.count, (d <= 0.15 * (1 + 1e-9)).sum(axis=1))
    assert np.array_equal(nb.index[:, 0], np.arange(200))
    for i in (0, 57, 199):
        assert set(nb.index[i, nb.mask[i]]) == set(np.flatnonzero(d[i] <= 0.15))


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_support_offsets_by_axis_equal_the_broadcast_difference(dim):
    from dtmgen.runtime.neighbours import support_offsets

    pts = np.random.default_rng(dim).uniform(size=(120, dim))
    nb = find_neighbours(pts, 0.3)
    rows = slice(30, 90)
    got = support_offsets(np.ascontiguousarray(pts.T), nb.index[rows], rows)
    assert np.array_equal(got, pts[nb.index[rows]] - pts[rows][:, None, :])  # bit for bit


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_both_support_searches_give_the_same_rows(monkeypatch, dim):
    from dtmgen.runtime import neighbours

    rng = np.random.default_rng(dim)
    pts = rng.uniform(size=(400, dim))
    pts[100:150] = pts[150] + rng.normal(scale=0.01, size=(50, dim))  # a dense cluster the sample misses
    pairs = find_neighbours(pts, 0.2)
    monkeypatch.setattr(neighbours, "KNN_FROM", 0)
    monkeypatch.setattr(neighbours, "KNN_SAMPLE", 3)  # a first k far too small: it must double
    nearest = find_neighbours(pts, 0.2)
    assert np.array_equal(pairs.index, nearest.index) and np.array_equal(pairs.mask, nearest.mask)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    assert np.array_equal(nearest.count, (d <= 0.2 * (1 + 1e-9)).sum(axis=1))


def test_canonical_order_in_threaded_blocks_equals_one_block(monkeypatch):
    from dtmgen.runtime import neighbours

    pts = np.random.default_rng(7).uniform(size=(1000, 2))
    whole = find_neighbours(pts, 0.1)
    monkeypatch.setattr(neighbours, "ORDER_BLOCK", 37)  # 28 blocks over the thread pool
    blocked = find_neighbours(pts, 0.1)
    assert np.array_equal(whole.index, blocked.index) and np.array_equal(whole.mask, blocked.mask)


@pytest.mark.parametrize(
    ("scene", "grid", "rho"),
    [
        ("laplace2d", {"spacing": 0.25}, 4.0),  # the thesis's 629 nodes
        ("plate", {"counts": (61, 13)}, 4.0),  # narrower than two supports across
        ("plate", {"counts": (5, 3)}, 4.0),  # no node has the whole stencil
        ("plate", {"counts": (40, 9)}, 1.0),  # unequal steps: the coarser axis falls outside r
        ("poisson2d", {"counts": (7, 23)}, 3.3),
        ("poisson2d", {"spacing": 0.25}, 5.1),  # rho 5: 440 of the 629 nodes nearer a face than the reach
        ("poisson2d", {"spacing": 0.5}, 5.1),  # 171 nodes, every one near a face
        ("poisson3d", {"nodes": 3000}, 2.5),
        ("bvp1d", {"nodes": 50}, 3.0),
    ],
)
def test_lattice_supports_equal_the_kd_tree_search(scene, grid, rho):
    nodes = uniform_grid(load_scene(scene), **grid)
    assert nodes.lattice is not None and nodes.lattice.describes(nodes.points)
    searched = find_neighbours(nodes.points, rho * nodes.spacing)
    stencil = find_neighbours(nodes.points, rho * nodes.spacing, nodes.lattice)
    assert np.array_equal(searched.index, stencil.index)  # same nodes, same (canonical) order, same padding
    assert np.array_equal(searched.mask, stencil.mask)
    _assert_classes_are_the_rows(stencil)


def _assert_classes_are_the_rows(nb) -> None:
    """The stencil supports' classes are the distinct rows of index differences, one to one."""
    keys = nb.index.astype(np.int64) - np.arange(len(nb.index))[:, None]
    keys[~nb.mask] = np.iinfo(np.int64).max
    _, row = np.unique(keys, axis=0, return_inverse=True)
    pairs = np.unique(np.stack([nb.classes, row.ravel()], axis=1), axis=0)
    assert len(pairs) == len(np.unique(nb.classes)) == len(np.unique(row))


@settings(max_examples=40, deadline=None)
@given(
    st.sampled_from([("bvp1d", 1), ("poisson2d", 2), ("poisson3d", 3)]),
    st.lists(st.integers(2, 14), min_size=3, max_size=3),
    st.one_of(st.floats(0.3, 4.6), st.floats(4.6, 300.0)),  # to supports far wider than the grid
)
def test_lattice_supports_equal_the_search_on_random_grids(scene_dim, counts, rho):
    """Any box grid (unequal steps per axis, grids narrower than the support, supports down to the
    node alone): the stencil gives the search's rows, order and padding."""
    scene, dim = scene_dim
    nodes = uniform_grid(load_scene(scene), counts=tuple(counts[:dim]))
    radius = rho * nodes.spacing
    searched = find_neighbours(nodes.points, radius)
    stencil = find_neighbours(nodes.points, radius, nodes.lattice)
    assert np.array_equal(searched.index, stencil.index) and np.array_equal(searched.mask, stencil.mask)
    _assert_classes_are_the_rows(stencil)
    assert searched.classes is None  # a search knows no classes


def test_a_support_far_wider_than_the_grid_costs_the_grid_and_keeps_each_node_first():
    """rho = 10^5 on a 40 x 3 x 3 grid: the stencil stops at the grid (no (2 10^5)^3 box), and
    where the canonical order's quantisation ties every neighbour the node itself still comes
    first (the assembly's contract); both paths then keep their own order of the ties."""
    nodes = uniform_grid(load_scene("poisson3d"), counts=(40, 3, 3))
    radius = 1e5 * nodes.spacing
    searched = find_neighbours(nodes.points, radius)
    stencil = find_neighbours(nodes.points, radius, nodes.lattice)
    assert stencil.index.shape == (360, 360) and stencil.mask.all()
    for nb in (searched, stencil):
        assert np.array_equal(nb.index[:, 0], np.arange(360))
    assert np.array_equal(np.sort(searched.index, axis=1), np.sort(stencil.index, axis=1))


def test_a_box_far_from_the_origin_keeps_its_lattice_and_solves_as_searched():
    """Grid points of a box at x = 3.6e7 lie a few 1e-9 off ``origin + p * step`` (their own
    rounding): the lattice must still describe them, give the searched supports, and the solve
    equal the searched one (to rounding: the banded LU then runs in the grid's band order, not RCM's)."""
    from dataclasses import replace

    from dtmgen.runtime import solve
    from dtmgen.scene.domains import Box

    scene = replace(load_scene("poisson2d"), domain=Box([[36002844.53, 36002880.41], [0, 9]]))
    grid = uniform_grid(scene, counts=(85, 21))
    assert grid.lattice is not None and grid.lattice.describes(grid.points)
    a = find_neighbours(grid.points, 3.3 * grid.spacing)
    b = find_neighbours(grid.points, 3.3 * grid.spacing, grid.lattice)
    assert np.array_equal(a.index, b.index) and np.array_equal(a.mask, b.mask)
    searched = solve(scene, SolveOptions(method="dtm3", order=2, rho=3.3), nodes=replace(grid, lattice=None))
    stencil = solve(scene, SolveOptions(method="dtm3", order=2, rho=3.3), nodes=grid)
    assert stencil.extra["solver"] == searched.extra["solver"] == "banded"
    np.testing.assert_allclose(stencil.values, searched.values, rtol=0, atol=1e-13)


def test_only_uncarved_tensor_grids_carry_a_lattice_and_a_wrong_one_is_refused():
    from dataclasses import replace

    assert uniform_grid(load_scene("kirsch"), spacing=0.5).lattice is None  # carved around the hole
    scene = load_scene("poisson2d")
    jittered = jittered_grid(scene, spacing=0.25, jitter=0.2)
    assert jittered.lattice is None
    grid = uniform_grid(scene, spacing=0.25)
    with pytest.raises(ValueError, match="not the lattice's nodes"):
        find_neighbours(jittered.points, 1.0, grid.lattice)
    swapped = replace(grid.lattice, counts=grid.lattice.counts[::-1])  # same count, other order
    assert not swapped.describes(grid.points)


def test_grid_by_counts_per_axis():
    nodes = uniform_grid(load_scene("plate"), counts=(61, 13))
    assert nodes.count == 793 and np.isclose(nodes.spacing, 1 / 60)
    with pytest.raises(NodeError, match="exactly one"):
        uniform_grid(load_scene("plate"), spacing=0.1, counts=(3, 3))


def test_neighbour_order_is_canonical_so_interior_patterns_repeat():
    from dtmgen.runtime.local import _distinct_patterns

    nodes = uniform_grid(load_scene("poisson2d"), spacing=0.25)
    nb = find_neighbours(nodes.points, 1.25)
    offsets = (nodes.points[nb.index] - nodes.points[:, None]) / 0.25
    first, inverse = _distinct_patterns(offsets, nb.mask)
    assert len(first) < nodes.count / 3  # 629 nodes, far fewer distinct stencils
    interior = np.flatnonzero(np.all((nodes.points > 1.25) & (nodes.points < [2.75, 7.75]), axis=1))
    assert len(set(inverse[interior])) == 1  # every fully interior node has the same pattern
    assert np.array_equal(nb.index[:, 0], np.arange(nodes.count))


def test_row_blocks_build_the_same_matrix_as_coo_triplets():
    import scipy.sparse as sps

    from dtmgen.runtime.assembly import RowBlocks

    rng = np.random.default_rng(4)
    builder, rows_all, cols_all, vals_all = RowBlocks((50, 40)), [], [], []
    for length in (3, 1, 5):  # equal-length blocks, rows distinct within each, columns repeating
        rows = rng.permutation(50)[:20]
        cols = rng.integers(0, 40, size=(20, length))
        vals = rng.normal(size=(20, length))
        builder.add(rows, cols, vals)
        rows_all.append(np.repeat(rows, length)), cols_all.append(cols.ravel()), vals_all.append(vals.ravel())
    lengths = rng.integers(0, 4, size=10)  # a block of variable-length rows, as a CSR product gives
    rows = rng.permutation(50)[:10]
    cols, vals = rng.integers(0, 40, size=lengths.sum()), rng.normal(size=lengths.sum())
    builder.add(rows, cols, vals, lengths=lengths)
    rows_all.append(np.repeat(rows, lengths)), cols_all.append(cols), vals_all.append(vals)
    rows = rng.permutation(50)[:33]  # chunked: entries produced per row range, chunks over threads
    cols, vals = rng.integers(0, 40, size=(33, 4)), rng.normal(size=(33, 4))
    builder.add_chunked(rows, 4, lambda lo, hi: (cols[lo:hi], vals[lo:hi]), chunk=5)
    rows_all.append(np.repeat(rows, 4)), cols_all.append(cols.ravel()), vals_all.append(vals.ravel())
    built = builder.build()
    expected = sps.csr_matrix(
        (np.concatenate(vals_all), (np.concatenate(rows_all), np.concatenate(cols_all))), shape=(50, 40)
    )
    assert built.has_canonical_format and abs(built - expected).max() < 1e-14
    with pytest.raises(ValueError, match="names a row twice"):
        builder.add(np.array([1, 1]), np.zeros((2, 1), dtype=int), np.ones((2, 1)))


def test_allocator_setting_is_applied_once_on_glibc_and_can_be_declined(monkeypatch):
    import ctypes
    import platform

    from dtmgen.runtime import allocator

    allocator.keep_freed_memory.cache_clear()
    monkeypatch.setenv("DTMGEN_SYSTEM_MALLOC", "1")
    assert allocator.keep_freed_memory() is False  # declined: mallopt is not called
    allocator.keep_freed_memory.cache_clear()
    monkeypatch.delenv("DTMGEN_SYSTEM_MALLOC")
    try:
        ctypes.CDLL("libc.so.6").mallopt  # noqa: B018 (probing for glibc)
        glibc = platform.system() == "Linux"
    except (OSError, AttributeError):
        glibc = False
    assert allocator.keep_freed_memory() is glibc
    allocator.keep_freed_memory.cache_clear()


def test_known_offsets_per_pattern_equal_the_per_node_products():
    """o = A^-1 C with C_k = -sum_e moments[k, e] c_known[n, e, field(k)], c_known = K~ s_n: the
    per-pattern contraction (two fields, free coefficients of both) against the direct per-node one."""
    from dtmgen.runtime.methods.base import known_offset

    rng = np.random.default_rng(7)
    u, n, n_free, F, n_e, n_s = 3, 11, 5, 2, 6, 4
    own_field = np.array([0, 1, 0, 1, 1])
    Ainv, moments = rng.normal(size=(u, n_free, n_free)), rng.normal(size=(u, n_free, n_e))
    known, sources = rng.normal(size=(F, n_e, n_s)), rng.normal(size=(n, n_s))
    pattern = rng.integers(0, u, size=n)
    c_known = np.einsum("fes,ns->nef", known, sources)
    C = -np.einsum("nke,nek->nk", moments[pattern], c_known[:, :, own_field])
    expected = (Ainv[pattern] @ C[:, :, None])[..., 0]
    own = np.equal.outer(own_field, np.arange(F))
    G = np.einsum("uik,uke,kf->uife", Ainv, moments, own)
    assert np.allclose(known_offset(G, known, pattern, sources), expected, rtol=1e-12, atol=1e-12)


def test_moment_systems_invert_directly_where_well_conditioned_and_by_the_svd_elsewhere():
    """``solve_moments``: the LU inverse for well-conditioned patterns, the SVD pseudo-inverse
    (zero singular values dropped) for the rest, in one batch; the condition is the 1-norm one
    from the LU inverse (within a factor n of the 2-norm one) and the singular values' ratio where
    the SVD solves."""
    from dtmgen.runtime.local_algebra import INVERSE_CONDITION
    from dtmgen.runtime.methods.moments import solve_moments

    rng = np.random.default_rng(7)
    A = rng.standard_normal((6, 5, 5)) + 5 * np.eye(5)
    A[2, :, 4] = A[2, :, 3]  # rank deficient: a repeated column
    A[4] = np.diag([1.0, 1.0, 1.0, 1.0, 1e-12])  # conditioned past the direct inverse's limit
    B = rng.standard_normal((6, 5, 3, 2))
    system = solve_moments(A, B, np.zeros((6, 5, 4)))
    expected = np.linalg.pinv(A, rcond=1e-15)
    local = np.einsum("uij,ujmf->uimf", expected, B)
    for got, want, got_local, want_local in zip(system.inverse, expected, system.local, local, strict=True):
        assert np.abs(got - want).max() <= 1e-9 * np.abs(want).max()  # each pattern to its own scale
        assert np.abs(got_local - want_local).max() <= 1e-9 * np.abs(want_local).max()
    assert system.condition[2] > 1e14 and system.condition[4] == pytest.approx(1e12)
    good = [0, 1, 3, 5]
    assert np.allclose(system.condition[good], np.linalg.cond(A[good], 1), rtol=1e-10)
    two_norm = np.linalg.cond(A[good])
    assert (system.condition[good] <= 5 * two_norm).all() and (system.condition[good] >= two_norm / 5).all()
    assert (system.condition[[0, 1, 3, 5]] < INVERSE_CONDITION).all()


def test_a_library_solve_leaves_the_allocator_and_blas_threads_as_it_found_them(monkeypatch):
    from threadpoolctl import threadpool_info

    from dtmgen.runtime import allocator, solve

    calls = []
    monkeypatch.delenv("DTMGEN_TUNE_MALLOC", raising=False)
    monkeypatch.setattr(allocator, "keep_freed_memory", lambda: calls.append(1) or True)
    monkeypatch.setattr("dtmgen.runtime.solver.keep_freed_memory", allocator.keep_freed_memory)
    before = [(i["internal_api"], i["num_threads"]) for i in threadpool_info()]
    solve("poisson2d", SolveOptions(method="dtm3", order=2, spacing=0.5))
    assert calls == []  # a process-wide setting is not the library's to make
    assert [(i["internal_api"], i["num_threads"]) for i in threadpool_info()] == before
    monkeypatch.setenv("DTMGEN_TUNE_MALLOC", "1")
    solve("poisson2d", SolveOptions(method="dtm3", order=2, spacing=0.5))
    assert calls == [1]  # opted in


@pytest.mark.parametrize(
    ("scene", "grid", "rho"), [("poisson3d", {"nodes": 3000}, 3.5), ("poisson2d", {"spacing": 0.25}, 5.1)]
)
def test_lattice_patterns_from_the_support_classes_equal_those_from_every_row(scene, grid, rho):
    """One row hashed per support class: the same patterns, in the same order, with the same first
    nodes as hashing every node's row, in any block of the grid."""
    from dtmgen.runtime.local import _lattice_patterns

    nodes = uniform_grid(load_scene(scene), **grid)
    nb = find_neighbours(nodes.points, rho * nodes.spacing, nodes.lattice)
    n = len(nb.index)
    for lo, hi in [(0, n), (0, n // 3), (n // 3, n // 3 + 200), (n - 150, n)]:
        rows = _lattice_patterns(nb.index[lo:hi], nb.mask[lo:hi], lo)
        classes = _lattice_patterns(nb.index[lo:hi], nb.mask[lo:hi], lo, nb.classes[lo:hi])
        assert len(rows[0]) > 1
        assert np.array_equal(rows[0], classes[0]) and np.array_equal(rows[1], classes[1])
