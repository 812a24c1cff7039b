"""Rows on shared patterns written equilibrated and pruned from a table per pattern: the same
matrix, scale and right-hand side, bit for bit, as assembling every row, then SciPy's sort and
sum, the row equilibration and the negligible entries' drop over the whole matrix."""

import numpy as np
import pytest

from dtmgen import SolveOptions, load_scene
from dtmgen.runtime import assembly, jittered_grid
from dtmgen.runtime.assembly import final_pattern_rows
from dtmgen.runtime.negligible import NEGLIGIBLE
from dtmgen.runtime.solver import discretise, prepare


def test_a_pattern_row_is_summed_scaled_and_pruned_as_the_whole_matrix_path_does():
    # slot 0 the node itself (offset 0), two padding slots repeating it, one negligible entry
    lead = np.array([[0, 3, -2, 0, 5, 0]])
    weights = np.array([[0.5, -4.0, 1e-20, 0.0, 2.0, 0.0]])
    table = final_pattern_rows(weights.copy(), lead, diagonal=1.0)
    # columns -2 (negligible after scaling: dropped), 0 (0.5 + 1 + 0 + 0), 3, 5; largest |-4|
    assert np.array_equal(table.offsets, [0, 3, 5]) and np.array_equal(table.length, [3])
    assert np.array_equal(table.values, np.array([1.5, -4.0, 2.0]) * (1.0 / 4.0))
    assert table.scale[0] == 0.25 and 1e-20 * 0.25 <= NEGLIGIBLE
    assert final_pattern_rows(np.zeros((1, 3)), np.array([[0, 1, 0]]), 0.0) is None  # an empty row


def _both(monkeypatch, scene_name, method, order, node_set=None, **options):
    """The discretisation with the fused rows and with every row written, and whether each call for
    a table (on the fused side only) gave one."""
    scene = load_scene(scene_name)
    opts = SolveOptions(method=method, order=order, **options)
    setup = prepare(scene, opts, nodes=node_set)
    tables = []
    original = assembly.final_pattern_rows

    def spy(*args):
        table = original(*args)
        tables.append(table is not None)
        return table

    monkeypatch.setattr(assembly, "final_pattern_rows", spy)
    out = []
    for fused in (True, False):
        monkeypatch.setattr(assembly, "FUSED_ROWS", fused)
        out.append(discretise(scene, setup=setup))
    return (*out, tables)


@pytest.mark.parametrize(
    ("scene_name", "method", "order", "options", "tabled"),
    [
        ("poisson2d", "dtm4", 4, {"nodes": 900}, True),
        ("poisson2d", "ssph", 3, {"nodes": 900}, True),  # the PDE's row over several free coefficients
        ("poisson3d", "dtm4", 4, {"nodes": 3375}, True),
        ("poisson3d", "dtm3", 2, {"nodes": 1000}, True),
        ("diffusion2d", "dtm4", 4, {"nodes": 900}, False),  # variable coefficients: a row per node
        ("biharmonic2d", "dtm4", 4, {"nodes": 900}, None),  # fictitious nodes' rows
        ("lshape", "dtm4", 4, {"spacing": 0.05}, None),  # generated nodes: some shared patterns off a lattice
    ],
)
def test_fused_rows_give_the_whole_matrix_paths_system_bit_for_bit(
    monkeypatch, scene_name, method, order, options, tabled
):
    fused, whole, tables = _both(monkeypatch, scene_name, method, order, **options)
    assert tabled is None or any(tables) == tabled  # rows written from tables where patterns are shared
    for a, b in ((fused.matrix.data, whole.matrix.data), (fused.matrix.indices, whole.matrix.indices)):
        assert a.dtype == b.dtype and np.array_equal(a, b)
    assert np.array_equal(fused.matrix.indptr, whole.matrix.indptr)
    assert np.array_equal(fused.rhs, whole.rhs, equal_nan=True)
    assert fused.matrix.has_canonical_format


def test_grid_rows_take_the_tables_and_scattered_rows_do_not(monkeypatch):
    _, _, tables = _both(monkeypatch, "poisson3d", "dtm4", 2, nodes=1000)
    assert tables and all(tables)  # a grid's interior: tables, on the fused side only
    scene = load_scene("poisson2d")
    _, _, tables = _both(monkeypatch, "poisson2d", "dtm4", 4, node_set=jittered_grid(scene, 0.1, 0.2))
    assert not tables  # a pattern per node: no pattern is shared enough for a table


def test_distinct_values_by_counting_are_numpys_unique():
    from dtmgen.runtime.assembly import distinct_values

    rng = np.random.default_rng(3)
    for size, count in ((1, 1), (40, 3), (2000, 90), (3000, 70_000)):  # the last past 16 bits
        values = rng.integers(0, count, size)
        expected = np.unique(values, return_index=True, return_inverse=True)
        for got, want in zip(distinct_values(values, count), expected, strict=True):
            assert np.array_equal(got, want.ravel())
