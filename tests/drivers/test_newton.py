"""Newton's method and continuation on nonlinear scenes (drivers/newton.py, drivers/continuation.py).

Golden values: the Bratu problem in 1D has the closed form u = -2 log(cosh((x - 1/2) theta/2) /
cosh(theta/4)) with theta = sqrt(2 lam) cosh(theta/4); its branch turns at lam_c = 3.513830719
(theta_c = 4.798714561, where d lam / d theta = 0), with max u = 2 log cosh(theta_c / 4) there.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import sympy as sp

from dtmgen import Box, Scene, SceneError, SolveOptions, boundary_equations, dirichlet
from dtmgen.api import NewtonError, solve
from dtmgen.cli import main
from dtmgen.drivers.continuation import continue_branch
from dtmgen.options import ContinuationOptions
from dtmgen.runtime import SolveError
from dtmgen.runtime import solve as solve_linear_scene
from tests.conftest import ROOT

BRATU1D_FOLD = 3.513830719
THETA_C = 4.798714561
FOLD_NORM = 2 * math.log(math.cosh(THETA_C / 4))


def _bratu1d(lam: float) -> Scene:
    x = sp.Symbol("x")
    u = sp.Function("u")
    theta = float(sp.nsolve(sp.Symbol("t") - sp.sqrt(2 * lam) * sp.cosh(sp.Symbol("t") / 4), 1.0))
    return Scene(
        name="bratu",
        coordinates=(x,),
        fields=(u,),
        equations=[sp.Eq(u(x).diff(x, 2) + lam * sp.exp(u(x)), 0)],
        domain=Box([[0, 1]]),
        boundary=[dirichlet("all", u(x), 0)],
        exact={u: -2 * sp.log(sp.cosh((x - sp.Rational(1, 2)) * theta / 2) / sp.cosh(theta / 4))},
    )


@pytest.mark.parametrize("method", ["dtm3", "dtm4", "ssph"])
def test_newton_converges_quadratically_on_bratu1d(method):
    r = solve("bratu1d", SolveOptions(method=method, order=4, spacing=0.05, estimate=False))
    history = r.extra["newton_residuals"]
    assert r.extra["newton_iterations"] == len(history) <= 5
    assert history[-1] < 1e-12
    # quadratic: each residual at most a modest constant times the square of the one before
    for before, after in zip(history, history[1:], strict=False):
        assert after <= 1e3 * before**2 + 1e-15
    assert r.l2_error_percent < 1e-3


@pytest.mark.parametrize("method, low", [("dtm3", 3.3), ("dtm4", 3.3), ("ssph", 3.0)])
def test_bratu1d_converges_at_the_expansion_order(method, low):
    scene = _bratu1d(2.0)
    spacings = (0.1, 0.05, 0.025)
    errors = [
        solve(scene, SolveOptions(method=method, order=4, spacing=s, estimate=False)).l2_error_percent for s in spacings
    ]
    rates = [math.log(errors[i] / errors[i + 1]) / math.log(2) for i in range(2)]
    assert min(rates) > low, (errors, rates)


@pytest.mark.slow
def test_nonlinear_heat_and_minimal_surface_converge_to_their_exact_solutions():
    for scene, method in (("nonlinear_heat2d", "dtm3"), ("minimal_surface", "dtm4"), ("minimal_surface", "ssph")):
        coarse, fine = (
            solve(scene, SolveOptions(method=method, order=4, spacing=s, estimate=False)) for s in (0.1, 0.05)
        )
        assert fine.l2_error_percent < coarse.l2_error_percent / 5, scene  # rate above 2.3 at order 4
        assert fine.extra["newton_iterations"] <= 6


def test_the_estimate_of_a_nonlinear_solve_comes_from_a_higher_order_newton_solve():
    r = solve("bratu1d", SolveOptions(method="dtm3", order=4, spacing=0.05))
    assert 0.5 < r.extra["estimated_error_percent"] / r.l2_error_percent < 2


def test_the_linear_runtime_refuses_a_nonlinear_scene_and_names_newton():
    with pytest.raises(SolveError, match="nonlinear.*Newton"):
        solve_linear_scene("bratu1d", SolveOptions(method="dtm3", order=4, spacing=0.1))


def test_an_unconverged_newton_iteration_is_an_error_with_its_history():
    with pytest.raises(NewtonError) as info:
        solve("bratu1d", SolveOptions(method="dtm3", order=4, spacing=0.05, max_newton=1, estimate=False))
    message = str(info.value)
    assert "did not converge in 1 iterations" in message and "residuals [" in message
    assert "continuation" in message and "--initial" in message
    assert len(info.value.history) == 2


def test_beyond_the_fold_newton_fails_loudly_not_silently():
    with pytest.raises(NewtonError, match="Newton iteration"):
        solve(_bratu1d_beyond(), SolveOptions(method="dtm3", order=4, spacing=0.05, estimate=False))


def _bratu1d_beyond() -> Scene:
    x = sp.Symbol("x")
    u = sp.Function("u")
    return Scene(
        name="bratu_beyond",
        coordinates=(x,),
        fields=(u,),
        equations=[sp.Eq(u(x).diff(x, 2) + 4 * sp.exp(u(x)), 0)],  # lam = 4 > lam_c: no solution
        domain=Box([[0, 1]]),
        boundary=[dirichlet("all", u(x), 0)],
    )


def test_an_initial_guess_selects_the_upper_bratu_branch():
    x = sp.Symbol("x")
    lower = solve(_bratu1d(2.0), SolveOptions(method="dtm3", order=6, spacing=0.05, estimate=False))
    upper = solve(
        _bratu1d(2.0),
        SolveOptions(method="dtm3", order=6, spacing=0.05, estimate=False, initial={"u": str(16 * x * (1 - x))}),
    )
    assert np.max(lower.values) == pytest.approx(2 * math.log(math.cosh(2.357551 / 4)), rel=1e-4)
    assert np.max(upper.values) > 2.5  # the other root of theta = 2 cosh(theta / 4), near 8.5: max u near 2.9


def test_nonlinear_boundary_conditions_are_refused_by_name():
    x = sp.Symbol("x")
    u = sp.Function("u")
    scene = Scene(
        name="nlbc",
        coordinates=(x,),
        fields=(u,),
        equations=[sp.Eq(u(x).diff(x, 2) + sp.exp(u(x)), 0)],
        domain=Box([[0, 1]]),
        boundary=[dirichlet("left", u(x), 0), boundary_equations("right", [sp.Eq(u(x).diff(x) + u(x) ** 2, 0)])],
    )
    with pytest.raises(SceneError, match="nonlinear in the fields"):
        solve(scene, SolveOptions(method="dtm3", order=4, spacing=0.1, estimate=False))


def test_continuation_passes_the_bratu1d_fold_and_locates_it():
    branch = continue_branch(
        "bratu1d",
        SolveOptions(method="dtm3", order=6, spacing=0.05),
        ContinuationOptions(parameter="lam", stop=10.0, start=0.0, step=0.5, max_norm=3.0),
    )
    assert len(branch.folds) == 1
    fold = branch.folds[0]
    assert fold["parameter"] == pytest.approx(BRATU1D_FOLD, rel=1e-6)
    assert fold["norm_inf"] == pytest.approx(FOLD_NORM, rel=1e-5)
    assert abs(fold["tangent_parameter_component"]) < 1e-8
    lams = [p.parameter for p in branch.points]
    assert max(lams) < fold["parameter"] + 1e-9  # no sampled point beyond the fold
    assert lams[-1] < lams[int(np.argmax(lams))]  # and the branch came back
    assert branch.stopped.startswith("norm_inf passed")
    # the work it reports: one linear solve per linearisation, some of them spent locating the fold
    assert branch.linearisations == branch.linear_solves >= 2 * len(branch.points)
    assert 0 < branch.fold_linearisations < branch.linearisations


def test_continuation_stops_at_the_stop_value_exactly():
    branch = continue_branch(
        "bratu1d",
        SolveOptions(method="dtm3", order=4, spacing=0.1),
        ContinuationOptions(parameter="lam", stop=2.0, start=0.0, step=0.4),
    )
    assert branch.points[-1].parameter == 2.0
    assert branch.folds == []
    assert branch.stopped == "lam reached 2"
    assert branch.linearisations == branch.linear_solves >= 2 * len(branch.points)
    assert branch.fold_linearisations == 0


def test_continuation_refuses_what_it_cannot_follow():
    with pytest.raises(SceneError, match="no parameter 'mu'"):
        continue_branch("bratu1d", SolveOptions(spacing=0.1), ContinuationOptions(parameter="mu", stop=1.0))
    with pytest.raises(SceneError, match="must differ"):
        continue_branch("bratu1d", SolveOptions(spacing=0.1), ContinuationOptions(parameter="lam", stop=1.0))


def test_cli_continue_writes_the_branch_files(tmp_path, capsys):
    out = tmp_path / "branch"
    argv = ["continue", "bratu1d", "--parameter", "lam", "--start", "0", "--stop", "10", "--order", "6"]
    assert main([*argv, "--spacing", "0.05", "--max-norm", "3", "--quiet", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "fold at lam = 3.5138" in text
    folds = json.loads((out / "fold.json").read_text())
    assert len(folds) == 1 and set(folds[0]) == {"parameter", "norm_inf"}
    assert folds[0]["parameter"] == pytest.approx(BRATU1D_FOLD, rel=1e-6)
    rows = (out / "branch.csv").read_text().splitlines()
    assert rows[0] == "parameter,norm_inf,norm_l2,newton_iterations" and len(rows) > 10
    data = json.loads((out / "branch.json").read_text())
    assert data["folds"][0]["parameter"] == folds[0]["parameter"] and len(data["points"]) == len(rows) - 1
    assert (out / "branch.png").read_bytes()[:4] == b"\x89PNG"


def test_cli_solve_reports_newton_and_takes_an_initial_guess(tmp_path, capsys):
    path = tmp_path / "r.json"
    argv = ["solve", "bratu1d", "--method", "ssph", "--order", "4", "--spacing", "0.1", "--initial", "x*(1-x)"]
    assert main([*argv, "--json", str(path)]) == 0
    assert "Newton: " in capsys.readouterr().out
    data = json.loads(path.read_text())
    assert data["newton_iterations"] == len(data["newton_residuals"]) >= 2
    assert data["options"]["initial"] == {"u": "x*(1-x)"}
    assert main(["solve", "bratu1d", "--method", "dtm3", "--spacing", "0.1", "--initial", "v=1"]) == 2


def test_cli_continue_on_a_linear_scene_is_refused(capsys):
    argv = ["continue", "bvp1d", "--parameter", "lam", "--stop", "1", "--out", "unused"]
    assert main(argv) == 2
    assert "no parameter 'lam'" in capsys.readouterr().err


@pytest.mark.parametrize("method", ["dtm3", "dtm4", "ssph"])
def test_a_nonlinear_system_converges(method):
    """Two fields coupled through a product and an exponential, manufactured exact solution."""
    x, y = sp.symbols("x y")
    u, v = sp.Function("u"), sp.Function("v")
    ue, ve = sp.sin(x) * sp.exp(y), sp.cos(x * y)

    def lap(f):
        return f.diff(x, 2) + f.diff(y, 2)

    scene = Scene(
        name="nlsys",
        coordinates=(x, y),
        fields=(u, v),
        equations=[
            sp.Eq(lap(u(x, y)) - u(x, y) * v(x, y), lap(ue) - ue * ve),
            sp.Eq(lap(v(x, y)) + u(x, y) ** 2 - sp.exp(v(x, y)), lap(ve) + ue**2 - sp.exp(ve)),
        ],
        domain=Box([[0, 1], [0, 1]]),
        boundary=[dirichlet("all", u(x, y), ue), dirichlet("all", v(x, y), ve)],
        exact={u: ue, v: ve},
    )
    coarse, fine = (solve(scene, SolveOptions(method=method, order=4, spacing=s, estimate=False)) for s in (0.1, 0.05))
    assert fine.l2_error_percent < coarse.l2_error_percent / 8  # rate above 3 at order 4
    assert fine.extra["newton_iterations"] <= 5 and fine.extra["newton_residuals"][-1] < 1e-14


@pytest.mark.slow
def test_the_python_example_of_docs_nonlinear_runs():
    import re

    text = (ROOT / "docs" / "nonlinear.md").read_text()
    (example,) = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    namespace: dict = {}
    exec(compile(example, "docs/nonlinear.md", "exec"), namespace)  # the repository's own text
    assert namespace["result"].extra["newton_iterations"] <= 5
    assert namespace["branch"].folds[0]["parameter"] == pytest.approx(BRATU1D_FOLD, rel=1e-6)


def test_verify_and_assert_converges_take_nonlinear_scenes(capsys):
    from dtmgen.testing import assert_converges

    study = assert_converges("bratu1d", "dtm4", 4, (0.1, 0.05, 0.025))
    assert study["rates"][-1] > 3.3
    assert main(["verify", "bratu1d", "--methods", "dtm4", "--orders", "4", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "refused" not in out and "dtm4       4 |" in out


def test_a_flat_branch_is_drawn_flat_without_an_offset_axis():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dtmgen.outputs.branch import flat_axis

    fig, ax = plt.subplots()
    values = [1.264, 1.264003, 1.264007]
    ax.plot([0, 1, 2], values)
    flat_axis(ax, values)
    fig.canvas.draw()
    assert ax.yaxis.get_offset_text().get_text() == ""  # no "1e-5+1.264"
    low, high = ax.get_ylim()
    assert high - low > 0.05 * 1.264  # a window of the branch's size, not of its variation
    plt.close(fig)
