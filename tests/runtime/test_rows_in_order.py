"""The global matrix's fit rows written in column order: the same CSR matrix as SciPy's row sort
gives, without that sort."""

import numpy as np
import pytest
import scipy.sparse as sps
import scipy.sparse._compressed as compressed

from dtmgen import SolveOptions, load_scene
from dtmgen.runtime import assembly, jittered_grid
from dtmgen.runtime.assembly import RowBlocks, ascending_supports
from dtmgen.runtime.solver import discretise, prepare


@pytest.fixture
def sorts(monkeypatch):
    """How many rows SciPy's ``csr_sort_indices`` sorted (its calls counted)."""
    counted = {"rows": 0}
    original = compressed.csr_sort_indices

    def counting(n_rows, *arrays):
        counted["rows"] += n_rows
        return original(n_rows, *arrays)

    monkeypatch.setattr(compressed, "csr_sort_indices", counting)
    return counted


def test_ascending_supports_sort_each_row_and_keep_the_padding_in_slot_order():
    rng = np.random.default_rng(0)
    support = rng.integers(0, 40, size=(30, 9)).astype(np.int32)
    support[:, 6:] = support[:, :1]  # padding: the node itself repeated
    weights = rng.normal(size=(30, 9, 2))
    ordered, moved = ascending_supports(support, weights)
    assert ordered.dtype == support.dtype and np.all(np.diff(ordered, axis=1) >= 0)
    expected = np.argsort(support, axis=1, kind="stable")
    assert np.array_equal(ordered, np.take_along_axis(support, expected, axis=1))
    assert np.array_equal(moved, np.take_along_axis(weights, expected[:, :, None], axis=1))


def test_sorted_blocks_build_the_canonical_matrix_without_scipys_row_sort(sorts):
    rng = np.random.default_rng(1)
    cols = np.sort(rng.integers(0, 30, size=(20, 6)), axis=1)  # in order, with repeats
    vals = rng.normal(size=(20, 6))
    rows = rng.permutation(25)[:20]
    expected = sps.csr_matrix((vals.ravel(), (np.repeat(rows, 6), cols.ravel())), shape=(25, 30))
    builder = RowBlocks((25, 30))
    builder.add_sorted(rows, 6, lambda lo, hi: (cols[lo:hi], vals[lo:hi]), chunk=7)
    others = np.setdiff1d(np.arange(25), rows)  # one-entry canonical rows beside them
    builder.add(others, others[:, None], np.ones((len(others), 1)), canonical=True)
    built = builder.build()
    expected = expected + sps.csr_matrix((np.ones(len(others)), (others, others)), shape=(25, 30))
    assert sorts["rows"] == 0 and built.has_canonical_format
    assert np.array_equal(built.indptr, expected.indptr) and np.array_equal(built.indices, expected.indices)
    assert np.array_equal(built.data, expected.data)
    # a row from two blocks is not in order as a whole: SciPy sorts, the same matrix
    builder.add_sorted(others[:3], 1, lambda lo, hi: (np.zeros((hi - lo, 1), dtype=int), np.ones((hi - lo, 1))))
    twice = builder.build()
    assert sorts["rows"] > 0
    extra = sps.csr_matrix((np.ones(3), (others[:3], np.zeros(3, dtype=int))), shape=(25, 30))
    assert abs(twice - (expected + extra)).max() == 0


def _matrices(monkeypatch, scene_name: str, method: str, spacing: float, scattered: bool, **options):
    """The discretised matrix with the rows in order and with SciPy's sort, and the setup."""
    scene = load_scene(scene_name)
    if scattered:
        opts = SolveOptions(method=method, order=4, **options)
        setup = prepare(scene, opts, nodes=jittered_grid(scene, spacing, 0.2))
    else:
        setup = prepare(scene, SolveOptions(method=method, order=4, spacing=spacing, **options))
    out = []
    for in_order in (True, False):
        monkeypatch.setattr(assembly, "ROWS_IN_ORDER", in_order)
        out.append(discretise(scene, setup=setup).matrix)
    return (*out, setup)


@pytest.mark.parametrize(
    ("scene_name", "method", "spacing", "scattered", "options"),
    [
        ("poisson2d", "dtm4", 0.1, True, {}),  # scattered: a sort per row, padded supports
        ("poisson2d", "dtm3", 0.1, True, {}),
        ("poisson2d", "ssph", 0.1, False, {}),  # a grid: each shared pattern's order once
        ("lshape", "dtm4", 0.05, False, {}),  # generated nodes: shared patterns off a lattice (their rows sorted alone)
        # two conditions a boundary node: the fictitious nodes' rows (in double: extended keeps SciPy's sort)
        ("biharmonic2d", "dtm4", 0.1, True, {"precision": "double"}),
    ],
)
def test_rows_in_order_give_scipys_sorted_matrix_exactly(
    monkeypatch, sorts, scene_name, method, spacing, scattered, options
):
    before = sorts["rows"]
    ordered, by_scipy, setup = _matrices(monkeypatch, scene_name, method, spacing, scattered, **options)
    assert sorts["rows"] - before == by_scipy.shape[0]  # only the SciPy side sorted its rows
    assert not setup.neighbours.mask.all()  # padding present: repeated columns to add
    assert ordered.has_canonical_format
    assert np.array_equal(ordered.indptr, by_scipy.indptr)
    assert np.array_equal(ordered.indices, by_scipy.indices)
    assert np.array_equal(ordered.data, by_scipy.data)
    check = sps.csr_matrix((ordered.data, ordered.indices, ordered.indptr), shape=ordered.shape)
    assert check.has_sorted_indices and check.has_canonical_format  # SciPy's own checks on the arrays


def test_shared_patterns_off_a_lattice_fall_back_to_sorting_their_rows(monkeypatch):
    calls = []
    original = assembly.ascending_supports

    def spy(support, weights):
        calls.append(len(support))
        return original(support, weights)

    monkeypatch.setattr(assembly, "ascending_supports", spy)
    ordered, by_scipy, setup = _matrices(monkeypatch, "lshape", "dtm4", 0.05, False)
    assert setup.nodes.lattice is None and calls  # some rows' pattern order did not sort them
    assert sum(calls) < setup.nodes.count  # but most rows took their pattern's order
    assert abs(ordered - by_scipy).max() == 0


def test_systems_of_fields_keep_scipys_sort(monkeypatch, sorts):
    """With two fields a padded support's repeats give columns s F, s F + 1, s F, ...: such rows
    are left to SciPy's sort, the same matrix either way."""
    ordered, by_scipy, setup = _matrices(monkeypatch, "kirsch", "dtm4", 0.1, False)
    assert sorts["rows"] == 2 * by_scipy.shape[0]  # both sides sorted by SciPy
    assert abs(ordered - by_scipy).max() == 0 and ordered.has_canonical_format


def test_extended_precision_and_products_only_keep_scipys_order(monkeypatch, sorts):
    """Extended precision's corrected padding weights need not vanish, so the order in which SciPy
    adds them is kept; a matrix for products only is neither sorted nor summed."""
    ordered, by_scipy, setup = _matrices(monkeypatch, "biharmonic2d", "dtm4", 0.1, True)
    assert sorts["rows"] == 2 * by_scipy.shape[0]  # both sides sorted by SciPy
    assert abs(ordered - by_scipy).max() == 0
    monkeypatch.setattr(assembly, "ROWS_IN_ORDER", True)
    scene = load_scene("poisson2d")
    products = discretise(
        scene, setup=prepare(scene, SolveOptions(method="dtm4", order=4, spacing=0.1)), products_only=True
    ).matrix
    assert not products.has_sorted_indices


@pytest.mark.parametrize("scene, spacing", [("kirsch", 0.25), ("plate", 1 / 15), ("poisson2d", 0.5)])
def test_the_assembled_matrix_itself_is_canonical_with_one_field_or_several(scene, spacing):
    """The matrix as ``assemble`` gives it (before the negligible entries are dropped): its rows
    sorted and each column once, checked on the raw arrays, not by the flag the code sets."""
    from dtmgen.runtime.assembly import assemble

    setup = prepare(scene, SolveOptions(method="dtm4", order=2, spacing=spacing, estimate=False))
    d = discretise(setup.scene, setup=setup)
    matrix = assemble(setup.module, d.basis, d.nodes, d.neighbours, d.fits, d.sources).matrix
    raw = sps.csr_matrix((matrix.data, matrix.indices, matrix.indptr), shape=matrix.shape)
    raw.has_canonical_format = False  # ask SciPy to look at the arrays
    indices = raw.indices.copy()
    for row in range(raw.shape[0]):
        part = indices[raw.indptr[row] : raw.indptr[row + 1]]
        assert np.all(np.diff(part) > 0), f"row {row} of {scene} not strictly increasing"
