"""Adaptive refinement as a user runs it (dtmgen.adapt): it reaches its target on the singular
L-shape with a fraction of the uniform grid's nodes, converges at the order's rate where the
uniform grid cannot, writes every finished iteration, and refuses what it cannot adapt."""

import json
import math

import numpy as np
import pytest

import dtmgen
from dtmgen.drivers.adapt import AdaptError
from dtmgen.options import AdaptOptions, OptionError, SolveOptions


def test_adaptive_refinement_reaches_the_target_where_a_finer_uniform_grid_does_not():
    run = dtmgen.adapt(
        "lshape_corner",
        SolveOptions(method="dtm4", order=2, spacing=0.125, solver="superlu"),
        AdaptOptions(target=0.01, uniform=False),
    )
    assert run.reached and run.stopped == "target"
    best = run.best_record
    assert best.estimated_error_percent <= 0.01
    assert best.l2_error_percent <= 0.02  # the estimate is within a factor 2 here
    assert run.corners and run.corners[0].exponent == pytest.approx(2 / 3)
    uniform = dtmgen.solve("lshape_corner", SolveOptions(method="dtm4", order=2, spacing=1 / 40, solver="superlu"))
    assert uniform.nodes.count > 5 * best.nodes
    assert uniform.l2_error_percent > 5 * best.l2_error_percent  # Eq. 5.4 = the L2 norm on its grid


@pytest.mark.slow
def test_adaptive_refinement_recovers_the_order_on_the_singular_corner():
    # uniform grids converge like N^(-2/3) in L2 at any order (u ~ r^(2/3)); graded ones at the
    # order's rate, N^(-p/2)
    run = dtmgen.adapt(
        "lshape_corner",
        SolveOptions(method="dtm4", order=4, spacing=0.125, solver="superlu"),
        AdaptOptions(target=2e-5, max_nodes=30_000),
    )
    assert run.best_record.l2_error_percent < 4e-5
    errors = [(h.nodes, h.l2_error_percent) for h in run.history]
    (n0, e0), (n1, e1) = errors[0], min(errors, key=lambda ne: ne[1])
    adaptive_rate = -math.log(e1 / e0) / math.log(n1 / n0)
    line = run.uniform
    uniform_rate = -math.log(line[-1]["l2_error_percent"] / line[0]["l2_error_percent"]) / math.log(
        line[-1]["nodes"] / line[0]["nodes"]
    )
    assert uniform_rate < 0.9
    assert adaptive_rate > 1.5


@pytest.mark.slow
def test_every_finished_iteration_is_on_disk_when_the_run_is_interrupted(tmp_path):
    lines = []

    def progress(text):
        lines.append(text)
        if "iteration 1," in text:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        dtmgen.adapt(
            "lshape_corner",
            SolveOptions(method="dtm4", order=2, spacing=0.125, solver="superlu"),
            AdaptOptions(target=1e-3),
            out=tmp_path,
            progress=progress,
        )
    history = json.loads((tmp_path / "history.json").read_text())
    assert [h["iteration"] for h in history] == [0, 1]
    assert {"nodes", "estimated_error_percent", "l2_error_percent", "seconds"} <= set(history[0])
    assert (tmp_path / "history.csv").read_text().count("\n") == 3
    result = json.loads((tmp_path / "result.json").read_text())
    best = min(history, key=lambda h: h["estimated_error_percent"])
    assert result["nodes"] == best["nodes"]
    for name in ("convergence.png", "nodes.png", "result.vtu"):
        assert (tmp_path / name).stat().st_size > 0
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary file left


@pytest.mark.slow
def test_the_outputs_of_a_finished_run(tmp_path):
    run = dtmgen.adapt(
        "lshape_corner",
        SolveOptions(method="dtm4", order=2, spacing=0.125, solver="superlu"),
        AdaptOptions(target=0.02),
        out=tmp_path,
    )
    summary = json.loads((tmp_path / "adapt.json").read_text())
    assert summary["reached"] and summary["singular_corners"][0]["point"] == [0.0, 0.0]
    uniform = json.loads((tmp_path / "uniform.json").read_text())
    assert uniform == run.uniform and len(uniform) >= 2
    assert [u["nodes"] for u in uniform] == sorted(u["nodes"] for u in uniform)


def test_refusals_before_any_solve():
    with pytest.raises(OptionError, match="target must be a positive"):
        AdaptOptions(target=0)
    with pytest.raises(OptionError, match="theta"):
        AdaptOptions(target=1, theta=1.5)
    with pytest.raises(AdaptError, match="node budget 50 is below the first node set's"):
        dtmgen.adapt(
            "lshape_corner", SolveOptions(method="dtm4", order=2, spacing=0.125), AdaptOptions(target=1, max_nodes=50)
        )
    with pytest.raises(AdaptError, match="dtm2"):
        dtmgen.adapt("lshape_corner", SolveOptions(method="dtm2", order=2, spacing=0.125), AdaptOptions(target=1))
    with pytest.raises(AdaptError, match="nonlinear"):
        dtmgen.adapt("bratu2d", SolveOptions(method="dtm4", order=4, spacing=0.1), AdaptOptions(target=1))
    with pytest.raises(AdaptError, match="coordinates"):
        dtmgen.adapt("diffusion2d", SolveOptions(method="dtm4", order=2, spacing=0.1), AdaptOptions(target=1))
    with pytest.raises(AdaptError, match="fourth order"):
        dtmgen.adapt("biharmonic2d", SolveOptions(method="dtm4", order=4, spacing=0.1), AdaptOptions(target=1))
    with pytest.raises(AdaptError, match="transient"):
        dtmgen.adapt("heat2d", SolveOptions(method="dtm4", order=2, spacing=0.1), AdaptOptions(target=1))
    with pytest.raises(AdaptError, match="order 17"):
        dtmgen.adapt("lshape_corner", SolveOptions(method="dtm4", order=16, spacing=0.125), AdaptOptions(target=1))


@pytest.mark.slow
def test_a_target_out_of_reach_ends_with_the_best_result_and_what_to_try():
    run = dtmgen.adapt(
        "lshape_corner",
        SolveOptions(method="dtm4", order=2, spacing=0.125, solver="superlu"),
        AdaptOptions(target=1e-9, max_nodes=3000, uniform=False),
    )
    assert not run.reached and run.stopped == "nodes"
    assert "the estimated error reached" in run.message and "--max-nodes" in run.message
    assert all(h.nodes <= 3000 for h in run.history)
    assert run.best_record.estimated_error_percent == min(h.estimated_error_percent for h in run.history)
    assert np.isfinite(run.best.values).all()
