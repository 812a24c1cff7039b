"""The error estimate's lean references: fits only where a global row uses them, and matrices
assembled for products only. The same estimate, to its printed digits and beyond, as references
fitted at every node with canonical matrices, and as references solved whole."""

from __future__ import annotations

import numpy as np
import pytest

from dtmgen.drivers import estimate as estimate_module
from dtmgen.options import SolveOptions
from dtmgen.runtime import solver as solver_module
from dtmgen.runtime.solver import discretise, prepare, solve


def _three_estimates(scene, **options):
    result = solve(scene, SolveOptions(**options), keep_solver=True)
    reuse = result.extra.pop("_reuse")
    opts = SolveOptions(**result.extra["options"])
    # the default supports in all three (a reference solved whole takes them; the nearest supports
    # are tested in test_estimate_support.py)
    lean = estimate_module.estimate_error(result, opts, reuse, support="default")
    full = estimate_module.estimate_error(result, opts, reuse, lean=False, support="default")
    whole = estimate_module.estimate_error(result, opts)
    return lean, full, whole


@pytest.mark.parametrize(
    "scene, options",
    [
        ("poisson2d", dict(method="dtm4", order=4, spacing=0.125)),  # 2D, a few Dirichlet nodes among many
        ("poisson3d", dict(method="dtm4", order=4, spacing=0.25)),  # 3D: 98 of 125 nodes set by Dirichlet rows
        ("plate", dict(method="dtm4", order=2, spacing=1 / 15)),  # a system with traction (natural) rows
    ],
)
def test_the_lean_references_give_the_estimate_of_the_whole_ones_to_its_printed_digits(scene, options):
    lean, full, whole = _three_estimates(scene, **options)
    assert lean.order == full.order == whole.order and lean.method == whole.method
    assert f"{lean.percent:.3g}" == f"{whole.percent:.3g}" == f"{full.percent:.3g}"  # as docs/estimates.md prints
    assert lean.percent == pytest.approx(whole.percent, rel=1e-6)
    np.testing.assert_allclose(lean.nodes, whole.nodes, rtol=0, atol=1e-6 * np.abs(whole.nodes).max())


def test_a_node_no_row_fits_keeps_a_one_neighbour_support_and_the_others_theirs():
    setup = prepare("poisson3d", SolveOptions(method="dtm4", order=6, spacing=0.25))
    nb, required = setup.neighbours, setup.required
    assert 0 < required.sum() < len(required)
    lean = estimate_module.supports_rows_use(nb, required)
    np.testing.assert_array_equal(lean.index[required], nb.index[required])
    np.testing.assert_array_equal(lean.mask[required], nb.mask[required])
    off = np.flatnonzero(~required)
    assert np.all(lean.count[off] == 1) and np.all(lean.index[off, 0] == off)
    assert nb.count[off].min() > 1 and lean.radius == nb.radius
    every = np.ones(len(required), dtype=bool)
    assert estimate_module.supports_rows_use(nb, every) is nb  # nothing to leave out: the same supports


def test_the_references_fit_fewer_patterns_where_dirichlet_rows_set_most_nodes(monkeypatch):
    """On a 3D grid with Dirichlet faces most nodes' fits are left out: the references factor one
    pattern for all of them instead of one per boundary node (the fits that cost most in 3D)."""
    counts = []
    real = solver_module.fitted

    def counted(setup):
        fitted = real(setup)
        counts.append(len(fitted[2].patterns))
        return fitted

    monkeypatch.setattr(solver_module, "fitted", counted)
    lean, full, _ = _three_estimates("poisson3d", method="dtm4", order=4, spacing=0.25)
    assert lean.percent == pytest.approx(full.percent, rel=1e-9)
    interior = 27  # 3^3 of the 5^3 nodes
    # the solve, the lean references, those fitted at every node (then solved whole): orders 6 and 5 each
    assert counts[1:3] == [interior + 1, interior + 1]  # one pattern per interior node, one shared
    assert all(c > 2 * interior for c in counts[3:5]), counts


def test_a_matrix_for_products_has_the_products_of_the_canonical_one():
    setup = prepare("poisson2d", SolveOptions(method="dtm4", order=6, spacing=0.125))
    products = discretise("poisson2d", setup=setup, products_only=True)
    canonical = discretise("poisson2d", setup=setup)
    assert not products.matrix.has_sorted_indices and canonical.matrix.has_canonical_format
    x = np.random.default_rng(0).standard_normal(canonical.matrix.shape[1])
    np.testing.assert_allclose(products.matrix @ x, canonical.matrix @ x, rtol=0, atol=1e-13 * np.abs(x).max())
    np.testing.assert_array_equal(products.rhs, canonical.rhs)
    products.matrix.sum_duplicates()  # what the reference's own solve gets where the correction does not serve
    assert products.matrix.has_canonical_format
    assert abs(products.matrix - canonical.matrix).max() <= 1e-15


def test_the_lower_reference_takes_its_known_transforms_from_the_higher_ones():
    options = SolveOptions(method="dtm4", order=6, spacing=0.125)
    higher = prepare("poisson2d", options)
    own = prepare("poisson2d", SolveOptions(method="dtm4", order=5), nodes=higher.nodes)
    known = (higher.module.SOURCES, higher.sources)
    taken = prepare("poisson2d", SolveOptions(method="dtm4", order=5), nodes=higher.nodes, known=known)
    assert 0 < own.sources.shape[1] < higher.sources.shape[1]
    np.testing.assert_allclose(taken.sources, own.sources, rtol=1e-15, atol=0)  # the same transforms
    marked = prepare("poisson2d", SolveOptions(method="dtm4", order=5), nodes=higher.nodes, known=(known[0], -known[1]))
    np.testing.assert_array_equal(marked.sources, -taken.sources)  # taken, not evaluated again
    fewer = (higher.module.SOURCES[:3], higher.sources[:, :3])  # not all there: evaluated
    np.testing.assert_array_equal(
        prepare("poisson2d", SolveOptions(method="dtm4", order=5), nodes=higher.nodes, known=fewer).sources, own.sources
    )


def test_the_correction_solve_applies_its_preconditioner_once_an_iteration(monkeypatch):
    """Right-preconditioned GMRES keeps its preconditioned directions: one product with the
    preconditioner (an AMG cycle at 10^5 nodes, the iterations' cost) an iteration, none more."""
    import scipy.sparse as sps
    import scipy.sparse.linalg as spla

    from dtmgen.runtime import linear

    n = 400
    main, off = 2.0 * np.ones(n), -np.ones(n - 1)
    A = sps.diags([off, main, off], [-1, 0, 1], format="csr")  # a 1D Laplacian
    B = sps.diags([off, main + 2e-6, off], [-1, 0, 1], format="csc")  # a nearby one (shifted, not a multiple)
    b = np.ones(n)
    watches = []

    class Watch(linear.StagnationWatch):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            watches.append(self)

    monkeypatch.setattr(linear, "StagnationWatch", Watch)
    calls = []
    nearby = spla.splu(B)

    def counted(r):
        calls.append(1)
        return nearby.solve(r)

    correction = linear.solve_correction(A, b, np.zeros(n), counted)
    exact = spla.spsolve(A.tocsc(), b)
    assert np.linalg.norm(A @ correction - b) <= 1e-8 * np.linalg.norm(b)
    np.testing.assert_allclose(correction, exact, rtol=1e-6)
    assert 2 <= watches[0].iterations == len(calls)
    calls.clear()
    exact_inverse = spla.splu(A.tocsc())
    once = linear.solve_correction(A, b, np.zeros(n), lambda r: (calls.append(1), exact_inverse.solve(r))[1])
    assert len(calls) == 1 and np.allclose(once, exact, rtol=1e-12)  # an exact inverse: one iteration, one product
