"""Eigen solves on nodes whose spacing varies: the source pencil against the runtime's fits with
sources on graded nodes, its unknowns of one size at fine and coarse nodes, the expansion's rate on
the square membrane with graded nodes, and the L-shaped membrane, whose re-entrant corner needs them
(docs/eigen.md, "Singular corners")."""

import numpy as np
import pytest

import dtmgen
from dtmgen import EigenOptions, SolveOptions, load_scene
from dtmgen.drivers.eigen import SourcePencil
from dtmgen.drivers.eigen.corners import corner_floor, corner_warnings, reentrant_corners
from dtmgen.runtime.solver import fitted, prepare
from tests.drivers.test_eigen import _sources_check

#: The square membrane's nodes, spacing varying sevenfold over the square (the advancing front).
SQUARE_GRADED = "{h0}*(0.25 + 1.5*x*y)"
LSHAPE_LAM1 = 9.6397238440219  # Betcke & Trefethen (2005)


def graded_square(h0):
    return SQUARE_GRADED.format(h0=h0)


def lowest_error(result, exact):
    return abs(float(np.sort(result.eigenvalues.real)[0]) / exact - 1)


@pytest.mark.parametrize("method", ["dtm3", "dtm4"])
def test_the_source_pencil_fits_graded_nodes_as_the_runtime_does_with_sources(method):
    """Each node fitted in its own units and returned in the common scaling: the pencil's
    coefficients from nodal values and scaled sources are the runtime's fit with those sources."""
    setup = prepare("membrane_square", SolveOptions(method=method, order=4, spacing=graded_square(0.1)))
    assert setup.ratio is not None and setup.ratio.max() / setup.ratio.min() > 5
    from_pencil, runtime = _sources_check(setup, method)
    assert np.allclose(from_pencil, runtime, rtol=1e-10, atol=1e-8 * np.abs(runtime).max())


def test_graded_nodes_scale_their_sources_by_their_own_spacing():
    """The scaled sources are of the size of the coefficients they set, at the node's own spacing:
    A1 Q (a node's sources to themselves) is of the size of lam h_i^2 (below 1) at the fine nodes by
    the corner and the coarse ones alike. Scaled by the node set's median spacing instead, it
    reached 557 on these nodes (spacing ratios 0.013 to 28)."""
    options = SolveOptions(method="dtm4", order=6, spacing="0.0001 + 0.15*sqrt(x^2 + y^2)")
    setup, basis, fits, _ = fitted(prepare("membrane_lshape", options))
    assert setup.ratio.min() < 0.02 and setup.ratio.max() > 20
    pencil = SourcePencil(setup, basis, fits)
    assert pencil.source_scale.shape == (len(pencil.required), pencil.n_r)
    own = (setup.h * setup.ratio[pencil.required])[:, None]  # each node's smoothing length
    top = np.round(np.log(pencil.source_scale[0]) / np.log(own[0, 0]))  # each relation's top degree
    assert set(top) <= set(range(2, 7))
    assert np.allclose(pencil.source_scale, own ** top[None, :], rtol=1e-10)
    assert np.abs(pencil.K_ss).max() < 0.1


@pytest.mark.parametrize(
    "method, order, rate",
    # measured from h0 = 0.05 to 0.025 (1860 and about 7400 nodes): 3.9, 3.3, 4.4, 5.7; from 0.1 to 0.05
    # the rate swings between 1.0 and 8.0 with the front's node placement (pre-asymptotic), so not measured there
    [
        ("dtm4", 4, 3.0),
        ("dtm3", 4, 3.0),
        ("ssph", 4, 3.0),
        pytest.param("dtm4", 6, 4.5, marks=pytest.mark.slow),
    ],
)
def test_graded_square_membrane_converges_at_the_expansions_rate(method, order, rate):
    exact = 2 * np.pi**2
    errors = []
    for h0 in (0.05, 0.025):
        options = SolveOptions(method=method, order=order, spacing=graded_square(h0), estimate=False,
                               eigen=EigenOptions(count=1))  # fmt: skip
        errors.append(lowest_error(dtmgen.eigen("membrane_square", options), exact))
    observed = np.log2(errors[0] / errors[1])
    assert observed > rate, (errors, observed)


def test_the_l_shapes_reentrant_corner_is_found():
    scene = load_scene("membrane_lshape")
    ((point, angle),) = reentrant_corners(scene.domain)
    assert np.allclose(point, [0, 0]) and np.isclose(angle, 1.5 * np.pi)
    assert reentrant_corners(load_scene("membrane_square").domain) == []
    ((point, angle),) = reentrant_corners(load_scene("lshape").domain)  # the other orientation's L
    assert np.allclose(point, [1, 1]) and np.isclose(angle, 1.5 * np.pi)


@pytest.mark.slow
def test_the_l_shaped_membrane_on_uniform_and_on_graded_nodes():
    """Uniform nodes converge as h^(4/3) and the estimate misses most of the error (it is warned
    about); nodes graded towards the corner reach 1.1e-4 on 720 nodes, where uniform nodes stay at
    2.1e-3 on 1281, and the estimate is within a small factor of the error again."""
    uniform = [
        dtmgen.eigen("membrane_lshape", SolveOptions(method="dtm4", order=4, spacing=h, eigen=EigenOptions(count=1)))
        for h in (0.1, 0.05)
    ]
    errors = [lowest_error(r, LSHAPE_LAM1) for r in uniform]
    assert 1.2 < np.log2(errors[0] / errors[1]) < 1.5  # measured 1.36
    first = uniform[1].ascending()[0]
    assert first.error / abs(first.value) < 0.1 * errors[1]  # measured 0.03 of the error
    assert any("re-entrant corner at [0.0, 0.0]" in w for w in uniform[1].warnings)
    options = SolveOptions(method="dtm4", order=4, spacing="0.001 + 0.15*sqrt(x^2 + y^2)", eigen=EigenOptions(count=1))
    graded = dtmgen.eigen("membrane_lshape", options)
    error = lowest_error(graded, LSHAPE_LAM1)
    assert graded.nodes.count < uniform[1].nodes.count
    assert error < errors[1] / 10  # measured 1.1e-4 against 2.1e-3
    first = graded.ascending()[0]
    assert 0.3 < first.error / abs(first.value) / error < 3  # measured 0.83
    assert first.extra["relative_error"] == pytest.approx(error)
    assert not any("re-entrant corner" in w for w in graded.warnings)


def test_the_corner_warning_compares_the_corners_floor_with_the_estimates():
    """The floor (h_c / L)^(4/3): 7.3e-3 on the uniform nodes of spacing 0.05 (L = 2), 4e-5 where the
    spacing is 1e-3 at the corner; an estimate below it is warned about, one above it is not."""
    scene = load_scene("membrane_lshape")
    ((point, angle),) = reentrant_corners(scene.domain)
    uniform = prepare(scene, SolveOptions(method="dtm4", order=4, spacing=0.05)).nodes
    graded = prepare(scene, SolveOptions(method="dtm4", order=4, spacing="0.001 + 0.15*sqrt(x^2 + y^2)")).nodes
    assert corner_floor(scene.domain, uniform, point, angle) == pytest.approx(0.025 ** (4 / 3))
    assert corner_floor(scene.domain, graded, point, angle) == pytest.approx(0.0005 ** (4 / 3), rel=1e-6)
    (warning,) = corner_warnings(scene, uniform, [6.4e-5, 5e-6])
    assert "re-entrant corner at [0.0, 0.0]" in warning and "eigenvalues 1, 2 (down to 5e-06)" in warning
    assert '--spacing "1e-5 + 0.1*sqrt(x^2 + y^2)"' in warning
    assert corner_warnings(scene, graded, [9.2e-5]) == []
    assert len(corner_warnings(scene, graded, [9.2e-5, 1e-6])) == 1  # the second eigenvalue's estimate is below it
    assert "no estimate was made" in corner_warnings(scene, graded, [None])[0]
    assert corner_warnings(load_scene("membrane_square"), uniform, [1e-12]) == []
