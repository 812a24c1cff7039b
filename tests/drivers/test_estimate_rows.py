"""The error estimate's reference rows for products only, written straight from the fits
(dtmgen/runtime/product_rows.py): every product with them is bit for bit that of the assembled,
equilibrated and pruned matrix, and so is the right-hand side (to its rounding on a grid, whose
known part is taken per pattern), on the kinds of rows
a reference has (grid interiors sharing one pattern, scattered nodes each their own, a system of two
fields with traction rows, curved boundary rows per node, node-dependent bases, fictitious nodes)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from dtmgen.drivers import estimate as estimate_module
from dtmgen.options import SolveOptions
from dtmgen.runtime.linear import SolveError
from dtmgen.runtime.product_rows import _equilibrated, product_system
from dtmgen.runtime.solver import discretise, fitted, prepare


def _both(scene, higher, per_unknown=2.0, **options):
    """The reference of order ``higher`` for a solve with ``options`` (its nodes), assembled and written."""
    nodes = prepare(scene, SolveOptions(**options)).nodes.real()
    setup = prepare(scene, estimate_module.reference_options(SolveOptions(**options), "dtm4", higher), nodes=nodes)
    if per_unknown is not None:
        setup = replace(setup, neighbours=estimate_module.nearest_supports(setup, per_unknown))
    setup = replace(setup, neighbours=estimate_module.supports_rows_use(setup.neighbours, setup.required))
    assembled = discretise(setup.scene, setup=replace(setup, timings={}), products_only=True)
    written = estimate_module._reference_system(replace(setup, timings={}), True)
    return assembled, written


@pytest.mark.parametrize(
    "scene, order, options",
    [
        ("poisson2d", 6, dict(spacing=0.125)),  # a grid: the interior on one pattern
        ("poisson2d", 5, dict(spacing=0.125, jitter=0.2)),  # jittered: a pattern per node
        ("plate", 4, dict(spacing=1 / 15)),  # two fields, traction rows
        ("kirsch", 4, dict(spacing=0.25)),  # a curved part: boundary rows per node
        ("diffusion2d", 4, dict(spacing=0.125)),  # coordinate-dependent coefficients: a basis per node
        ("biharmonic2d", 6, dict(spacing=0.125, precision="double")),  # fourth order: fictitious nodes' rows
        ("poisson3d", 6, dict(spacing=0.25)),  # 3D, most nodes set by Dirichlet rows
    ],
)
def test_the_written_rows_multiply_as_the_assembled_ones_bit_for_bit(scene, order, options):
    assembled, written = _both(scene, order, method="dtm4", order=order - 2, **options)
    a, b = assembled.matrix, written.matrix
    assert a.shape == b.shape and b.nnz >= a.nnz
    if np.count_nonzero(b.data) == b.nnz:  # mostly zeros: compacted to the assembled matrix's entries
        assert b.nnz == a.nnz
        np.testing.assert_array_equal(b.indptr, a.indptr)
    else:
        assert np.all(np.diff(b.indptr) == b.indptr[1])  # rows of one width: no placement row by row
    rng = np.random.default_rng(0)
    for x in (rng.standard_normal(a.shape[0]), assembled.rhs):
        np.testing.assert_array_equal(a @ x, b @ x)
    by_pattern = not np.any(written.fits.offset) and np.any(assembled.fits.offset)  # fitted without the known part
    assert by_pattern == (scene in ("poisson2d", "poisson3d") and "jitter" not in options)  # grids with sources
    if not by_pattern:  # the fits' own offsets: the same sums
        np.testing.assert_array_equal(assembled.rhs, written.rhs)
    else:  # a grid's known part by pattern (product_rows.known_by_pattern): the same sums in another order
        np.testing.assert_allclose(written.rhs, assembled.rhs, rtol=0, atol=1e-15 * np.abs(assembled.rhs).max())
    np.testing.assert_array_equal(assembled.direct, written.direct)
    # the fallback's canonical form is the assembled matrix's
    a.sum_duplicates(), b.sum_duplicates(), b.eliminate_zeros()
    a.eliminate_zeros()
    assert (a != b).nnz == 0


def test_rows_in_extended_precision_are_assembled():
    assembled, written = _both("biharmonic2d", 6, method="dtm4", order=4, spacing=0.125)  # auto: extended here
    if assembled.exact_matrix is None:
        pytest.skip("numpy's longdouble is no wider than double on this machine")
    assert written.exact_matrix is not None  # the assembled rows, whose rounding the solve would refine


def test_the_default_supports_write_the_same_rows_too():
    assembled, written = _both("poisson2d", 6, per_unknown=None, method="dtm4", order=4, spacing=0.25)
    x = np.random.default_rng(1).standard_normal(assembled.matrix.shape[0])
    np.testing.assert_array_equal(assembled.matrix @ x, written.matrix @ x)


def test_the_references_take_the_written_rows_and_their_assembly_seconds(monkeypatch):
    calls = []
    monkeypatch.setattr(
        "dtmgen.runtime.product_rows.product_system",
        lambda *args, **kw: calls.append(1) or product_system(*args, **kw),
    )
    from dtmgen.runtime.solver import solve

    result = solve("poisson2d", SolveOptions(method="dtm4", order=4, spacing=0.125), keep_solver=True)
    reuse = result.extra.pop("_reuse")
    estimate = estimate_module.estimate_error(result, SolveOptions(**result.extra["options"]), reuse)
    assert len(calls) == 2 and estimate.percent is not None
    assert all(stage["assembly"] > 0 for stage in estimate.stages.values())


def test_an_empty_row_is_named():
    rows = np.array([[1.0, -2.0], [0.0, 0.0]])
    with pytest.raises(SolveError, match="global row 7 is empty"):
        _equilibrated(rows, np.array([3, 7]))
    rows = np.array([[1.0, -2.0, 1e-17], [-0.5, 0.25, 0.0]])
    np.testing.assert_array_equal(_equilibrated(rows, np.array([0, 1])), [0.5, 2.0])
    np.testing.assert_array_equal(rows, [[0.5, -1.0, 0.0], [-1.0, 0.5, 0.0]])  # 5e-18 is below 2^-53: dropped


def test_fitted_is_what_the_written_rows_are_made_from():
    setup = prepare("poisson2d", SolveOptions(method="dtm4", order=4, spacing=0.25))
    _, basis, fits, _ = fitted(setup)
    checked, conditions = setup.boundary_data[1], setup.scene.conditions_needed
    system = product_system(setup.module, basis, setup.nodes, fits, setup.sources, conditions, checked)
    d = discretise("poisson2d", SolveOptions(method="dtm4", order=4, spacing=0.25))
    np.testing.assert_allclose(system.matrix.toarray(), d.matrix.toarray(), rtol=0, atol=0)


def test_pattern_labels_are_numpys_unique_without_a_sort():
    from dtmgen.runtime.product_rows import _labels

    rng = np.random.default_rng(3)
    for count, size in ((50, 1000), (3, 10), (4, 0), (5000, 5000)):
        pattern = rng.integers(0, count, size)
        expected = np.unique(pattern, return_index=True, return_inverse=True)
        for got, want in zip(_labels(pattern, count), expected, strict=True):
            np.testing.assert_array_equal(got, want.ravel())


def test_rows_past_the_32_bit_entry_count_get_64_bit_pointers():
    """4.3 million rows of 509 entries (3D order 6 on the default supports) are 2.2e9 entries: the
    pointers of 32-bit supports would wrap there, so they are 64-bit (SciPy keeps 32 bits only where
    the values fit)."""
    from dtmgen.runtime.product_rows import ENTRIES32_LIMIT, entry_dtype

    assert entry_dtype(100_000, 27, np.int32) == np.int32
    n_rows, width = 4_300_000, 509
    dtype = entry_dtype(n_rows, width, np.int32)
    assert dtype == np.int64 and n_rows * width >= ENTRIES32_LIMIT
    pointers = np.arange(0, n_rows * width + 1, width, dtype=dtype)
    assert pointers[-1] == n_rows * width and np.all(np.diff(pointers[-3:]) == width)
