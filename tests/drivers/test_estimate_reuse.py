"""The error estimate's references reuse the solve's supports and global solver: the same estimate
as solving each reference whole, and a whole solve wherever the reuse does not apply."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sps

import dtmgen
from dtmgen.drivers import estimate as estimate_module
from dtmgen.options import SolveOptions
from dtmgen.runtime import linear
from dtmgen.runtime.solver import prepare, solve


def _estimates(scene, monkeypatch=None, **options):
    """The estimate with the solve's reuse and with every reference solved whole, and the result."""
    result = solve(scene, SolveOptions(**options), keep_solver=True)
    reuse = result.extra.pop("_reuse")
    opts = SolveOptions(**result.extra["options"])
    reused = estimate_module.estimate_error(result, opts, reuse, support="default")  # the supports of whole solves
    whole = estimate_module.estimate_error(result, opts)
    return reused, whole, result


@pytest.mark.parametrize(
    "scene, options",
    [
        ("poisson2d", dict(method="dtm4", order=4, spacing=0.125)),
        ("poisson2d", dict(method="dtm3", order=2, spacing=0.125, jitter=0.2)),
        ("poisson2d", dict(method="ssph", order=2, spacing=0.25)),
        ("plate", dict(method="dtm4", order=2, spacing=1 / 15)),
        ("kirsch", dict(method="dtm4", order=2, spacing=0.25)),
        ("poisson3d", dict(method="dtm4", order=2, spacing=0.25)),
    ],
)
def test_the_reused_references_give_the_estimate_of_whole_solves(scene, options):
    reused, whole, _ = _estimates(scene, **options)
    assert reused.order == whole.order and reused.method == whole.method
    assert reused.percent == pytest.approx(whole.percent, rel=1e-5)
    np.testing.assert_allclose(reused.nodes, whole.nodes, rtol=0, atol=1e-5 * np.abs(whole.nodes).max())


def test_an_amg_solve_preconditions_its_references(monkeypatch):
    """Above the direct limit the solve's AMG cycle preconditions the references' GMRES."""
    monkeypatch.setattr(linear, "DIRECT_LIMIT", 100)
    calls = []
    real = linear.solve_correction

    def counted(*args, **kwargs):
        out = real(*args, **kwargs)
        calls.append(out is not None)
        return out

    monkeypatch.setattr(linear, "solve_correction", counted)
    reused, whole, result = _estimates("poisson2d", method="dtm4", order=4, spacing=0.0625)
    assert result.extra["solver"] == "amg" and calls == [True, True]
    assert reused.percent == pytest.approx(whole.percent, rel=1e-4)


def test_a_preconditioner_that_does_not_serve_falls_back_to_the_references_own_solve(monkeypatch):
    monkeypatch.setattr(linear, "solve_correction", lambda *args, **kwargs: None)
    reused, whole, _ = _estimates("poisson2d", method="dtm4", order=4, spacing=0.125)
    assert reused.percent == pytest.approx(whole.percent, rel=1e-8)


def test_fourth_order_references_in_extended_precision_are_solved_whole(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("a reference in extended precision must not take the correction")

    monkeypatch.setattr(linear, "solve_correction", refuse)
    reused, whole, _ = _estimates("beam", method="dtm4", order=4, spacing=0.1)
    assert reused.percent == pytest.approx(whole.percent, rel=1e-12)


def test_the_front_door_keeps_nothing_of_the_solver_in_its_result():
    result = dtmgen.solve("poisson2d", SolveOptions(method="dtm4", order=4, spacing=0.25))
    assert "_reuse" not in result.extra and result.extra["estimated_error_percent"] > 0
    quiet = dtmgen.solve("poisson2d", SolveOptions(method="dtm4", order=4, spacing=0.25, estimate=False))
    assert "_reuse" not in quiet.extra


def test_supports_found_before_are_taken_only_at_their_radius():
    first = prepare("poisson2d", SolveOptions(method="dtm4", order=4, spacing=0.125))
    same = prepare("poisson2d", SolveOptions(method="dtm4", order=5), nodes=first.nodes, neighbours=first.neighbours)
    assert same.kernel.radius * same.h == pytest.approx(first.neighbours.radius)
    assert same.neighbours is first.neighbours
    wider = prepare("poisson2d", SolveOptions(method="dtm4", order=6), nodes=first.nodes, neighbours=first.neighbours)
    assert wider.neighbours is not first.neighbours
    assert wider.neighbours.radius == pytest.approx(wider.kernel.radius * wider.h)
    assert wider.neighbours.radius > first.neighbours.radius


def test_the_correction_solve_converges_with_a_nearby_inverse_and_gives_up_on_a_useless_one():
    n = 400
    main, off = 2.0 * np.ones(n), -np.ones(n - 1)
    A = sps.diags([off, main, off], [-1, 0, 1], format="csr")  # a 1D Laplacian
    B = sps.diags([1.05 * off, 2.1 * main / 2.0 * 1.0, 1.05 * off], [-1, 0, 1], format="csc")  # a nearby one
    b = np.ones(n)
    start = np.zeros(n)
    nearby = sps.linalg.splu(B).solve
    correction = linear.solve_correction(A, b, start, nearby)
    exact = sps.linalg.spsolve(A.tocsc(), b)
    assert correction is not None and np.allclose(correction, exact, rtol=1e-5, atol=0)
    assert linear.solve_correction(A, b, exact, nearby) is not None  # already solved: a zero-size correction
    assert linear.solve_correction(A, b, start, lambda r: 0.0 * r) is None  # a preconditioner that is no inverse
    assert linear.solve_correction(A, b[:-1], start, nearby) is None  # another size


def test_an_ssph_solve_does_not_precondition_its_dtm4_references(monkeypatch):
    """SSPH's collocated rows and DTM-IV's fitted ones differ too much for one's inverse to serve
    the other (40 cycles a reference at 10^5 nodes): the references' matrices are solved."""

    def refuse(*args, **kwargs):
        raise AssertionError("an SSPH solve's preconditioner must not serve its DTM-IV references")

    monkeypatch.setattr(linear, "solve_correction", refuse)
    reused, whole, _ = _estimates("poisson2d", method="ssph", order=2, spacing=0.125)
    assert reused.method == "dtm4" and reused.percent == pytest.approx(whole.percent, rel=1e-8)
