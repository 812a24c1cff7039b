"""Sweeps on a real dask.distributed LocalCluster, trade outputs, verify, stability, guards."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from dtmgen import Box, Scene, SolveOptions, dirichlet
from dtmgen.cli import main
from dtmgen.runtime import SolveError, solve
from dtmgen.scene import SceneError
from dtmgen.studies.sweep import Config, local_client, pareto_front, recommend, run_config, run_sweep


@pytest.fixture(scope="module")
def worker_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("worker-cache")


@pytest.fixture(scope="module")
def client(worker_cache):
    # the workers start before tests/conftest.py's per-test cache: they get one of their own
    with pytest.MonkeyPatch.context() as env:
        env.setenv("DTMGEN_CACHE", str(worker_cache))
        c = local_client(2)
        yield c
        cluster = c.cluster
        c.close()
        cluster.close()


def test_workers_do_not_write_into_the_users_cache(client, tmp_path_factory):
    def cache_dir():
        from dtmgen.codegen import default_cache_dir

        return str(default_cache_dir())

    seen = client.run(cache_dir)
    assert len(seen) == 2
    base = tmp_path_factory.getbasetemp()
    for path in seen.values():
        assert Path(path).is_relative_to(base), path  # a folder of this test session, not ~/.cache/dtmgen


GOOD = [
    Config("poisson2d", SolveOptions(method="dtm4", order=2, spacing=1.0)),
    Config("poisson2d", SolveOptions(method="ssph", order=2, spacing=0.5)),
    Config("poisson2d", SolveOptions(method="dtm4", order=4, spacing=0.5)),
]
# DTM methods refuse kinked kernels
BAD = Config("poisson2d", SolveOptions(method="dtm3", order=2, spacing=1.0, kernel="linear"))


@pytest.mark.slow
def test_sweep_on_a_local_cluster_records_a_failing_configuration_and_goes_on(client, tmp_path):
    records = run_sweep(GOOD + [BAD], client, out=tmp_path, progress=False)
    statuses = [r["status"] for r in records]
    assert statuses == ["solved", "solved", "solved", "refused"]
    assert "no continuous first derivative" in records[-1]["reason"]
    assert all(r["peak_memory_mb"] > 0 and r["l2_error_percent"] > 0 for r in records[:3])
    saved = json.loads((tmp_path / "runs.json").read_text())
    assert {r["key"] for r in saved} == {c.key for c in GOOD + [BAD]}


@pytest.mark.slow
def test_a_worker_that_dies_takes_only_its_run(client, tmp_path):
    def crash_on_ssph(config):
        import os

        if config.options.method == "ssph":
            os._exit(3)  # the worker process dies under this run
        return run_config(config)

    records = run_sweep(GOOD, client, out=tmp_path, run=crash_on_ssph, progress=False)
    assert [r["status"] for r in records] == ["solved", "failed", "solved"]
    assert "worker died" in records[1]["reason"]


@pytest.mark.slow
def test_resume_skips_runs_already_done(client, tmp_path):
    run_sweep(GOOD[:2], client, out=tmp_path, progress=False)
    calls = []

    def counting(config):
        calls.append(config.key)  # runs in the worker: record via the returned value instead
        result = run_config(config)
        result["ran_again"] = True
        return result

    records = run_sweep(GOOD, client, out=tmp_path, resume=True, run=counting, progress=False)
    assert [bool(r.get("ran_again")) for r in records] == [False, False, True]


def test_pareto_front_and_recommendation():
    records = [
        {"status": "solved", "l2_error_percent": 1.0, "timings": {"total": 1.0, "generate": 0.0}},
        {"status": "solved", "l2_error_percent": 0.1, "timings": {"total": 2.0, "generate": 0.0}},
        {"status": "solved", "l2_error_percent": 0.5, "timings": {"total": 3.0, "generate": 0.0}},  # dominated
        {"status": "refused", "timings": {}},
    ]
    assert [r["l2_error_percent"] for r in pareto_front(records)] == [1.0, 0.1]
    assert recommend(records, 0.6)["l2_error_percent"] == 0.1
    assert recommend(records, 0.01) is None


@pytest.mark.slow
def test_trade_command_writes_every_output(tmp_path, capsys):
    out = tmp_path / "trade"
    code = main(
        [
            "trade",
            "poisson2d",
            "--methods",
            "ssph,dtm4",
            "--orders",
            "2,4",
            "--spacings",
            "1,0.5",
            "--params",
            "4",
            "--h-factors",
            "1",
            "--target",
            "1",
            "--out",
            str(out),
            "--workers",
            "2",
        ]
    )
    assert code == 0
    for name in ("runs.csv", "runs.json", "pareto.png", "recommendation.json"):
        assert (out / name).is_file()
    rec = json.loads((out / "recommendation.json").read_text())
    for key in (
        "nodes",
        "method",
        "order",
        "l2_error_percent",
        "max_local_condition",
        "residual",
        "timings",
        "options",
        "command",
    ):
        assert key in rec
    assert rec["l2_error_percent"] <= 1 and rec["command"].startswith("dtmgen solve poisson2d --method")
    printed = capsys.readouterr().out
    assert "Pareto set" in printed and "fastest to 1" in printed
    # the recommended command reruns the configuration with the same error
    rerun = main(["solve", "poisson2d", *rec["options"], "--json", str(tmp_path / "again.json")])
    assert rerun == 0
    again = json.loads((tmp_path / "again.json").read_text())
    assert again["l2_error_percent"] == pytest.approx(rec["l2_error_percent"], rel=1e-9)


def test_verify_prints_rates(capsys):
    assert main(["verify", "poisson2d", "--methods", "dtm4", "--orders", "2", "--levels", "2"]) == 0
    out = capsys.readouterr().out
    assert "dtm4" in out and "rates" in out


@pytest.mark.slow
def test_stability_quick_map_writes_heat_maps_and_a_summary(tmp_path, capsys):
    assert main(["stability", "bvp1d", "--methods", "ssph,dtm3", "--out", str(tmp_path), "--quick"]) == 0
    summary = json.loads((tmp_path / "stability.json").read_text())
    assert set(summary["stable_h"]) == {"ssph@20", "ssph@100", "dtm3@20", "dtm3@100"}
    assert len(list(tmp_path.glob("stability_bvp1d_*.png"))) == 3
    assert "S" in summary["refusals"]["ssph"]  # order 1 is below the PDE order: a clear refusal


def _scaled(s):
    x, y = sp.symbols("x y")
    T = sp.Function("T")(x, y)
    s = sp.nsimplify(s)
    exact = sp.sin(x / s) * sp.cos(y / s)
    return Scene(
        name="scaled",
        coordinates=(x, y),
        fields=(T,),
        equations=[sp.Eq(T.diff(x, 2) + T.diff(y, 2), -2 * exact / s**2)],
        domain=Box([[0, 4 * s], [0, 9 * s]]),
        boundary=[dirichlet("all", T, exact)],
        exact={T: exact},
    )


@pytest.mark.parametrize("method,order", [("ssph", 2), ("dtm3", 2), ("dtm4", 4)])
def test_scaling_the_whole_problem_leaves_the_relative_error_unchanged(method, order):
    errors = {
        s: solve(_scaled(s), SolveOptions(method=method, order=order, spacing=0.5 * s)).l2_error_percent
        for s in (1, 1e-6, 1e6)
    }
    for s in (1e-6, 1e6):
        assert errors[s] == pytest.approx(errors[1], rel=1e-6)


def test_residual_above_tolerance_is_refused():
    with pytest.raises(SolveError, match="residual"):
        solve("poisson2d", SolveOptions(method="dtm4", order=2, spacing=0.5, residual_tolerance=1e-30))


def test_non_finite_boundary_data_is_refused():
    x, y = sp.symbols("x y")
    T = sp.Function("T")(x, y)
    scene = Scene(
        name="nan",
        coordinates=(x, y),
        fields=(T,),
        equations=[sp.Eq(T.diff(x, 2) + T.diff(y, 2), 0)],
        domain=Box([[0, 1], [0, 1]]),
        boundary=[dirichlet("all", T, sp.log(x))],
    )
    with pytest.raises(SceneError, match=r"the boundary data on part 'left' .*overflows double precision \(-inf\)"):
        solve(scene, SolveOptions(method="dtm4", order=2, spacing=0.25))


def test_every_solved_run_reports_finite_guards():
    r = solve("poisson2d", SolveOptions(method="dtm3", order=2, spacing=0.5))
    assert np.isfinite(r.values).all() and r.residual < 1e-8 and np.isfinite(r.max_local_condition)
    assert r.extra["global_condition"] < 1e14


@pytest.mark.slow
def test_trade_on_an_external_scheduler(tmp_path, capsys):
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=":0") as cluster:
        code = main(
            [
                "trade",
                "poisson2d",
                "--methods",
                "dtm4",
                "--orders",
                "2",
                "--spacings",
                "1",
                "--params",
                "4",
                "--h-factors",
                "1",
                "--out",
                str(tmp_path),
                "--scheduler",
                cluster.scheduler_address,
            ]
        )
        assert code == 0
        assert len(cluster.scheduler.workers) == 1  # the cluster outlives the command
    runs = json.loads((tmp_path / "runs.json").read_text())
    assert [r["status"] for r in runs] == ["solved"]


def test_runs_are_ranked_without_the_one_time_scene_and_generation_costs():
    from dtmgen.studies.sweep import run_time

    first = {"timings": {"scene": 5.0, "generate": 0.4, "total": 5.55}}  # a worker's first run
    later = {"timings": {"scene": 0.0, "generate": 0.0, "total": 0.15}}
    assert run_time(first) == pytest.approx(0.15) and run_time(later) == pytest.approx(0.15)


def test_the_pareto_plot_labels_times_without_overlapping_labels(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dtmgen.studies import trade

    records = [
        {"status": "solved", "method": "dtm4", "l2_error_percent": e, "timings": {"total": t}, "config": {}}
        for t, e in ((0.15, 1.0), (0.9, 0.1), (6.0, 0.01))  # matplotlib's own minor labels overlap here
    ]
    shown = []
    original = plt.Figure.savefig

    def capture(fig, *args, **kwargs):
        fig.canvas.draw()
        ax = fig.axes[0]
        lo, hi = ax.get_xlim()
        renderer = fig.canvas.get_renderer()
        shown.extend(
            label.get_window_extent(renderer)
            for tick, label in ((t, t.label1) for t in ax.xaxis.get_major_ticks() + ax.xaxis.get_minor_ticks())
            if label.get_visible() and label.get_text() and lo <= tick.get_loc() <= hi
        )
        return original(fig, *args, **kwargs)

    plt.Figure.savefig = capture
    try:
        trade.pareto_plot(records, tmp_path / "pareto.png")
    finally:
        plt.Figure.savefig = original
    boxes = sorted(shown, key=lambda box: box.x0)
    assert len(boxes) >= 2  # the range is labelled ...
    assert all(a.x1 < b.x0 for a, b in zip(boxes, boxes[1:], strict=False))  # ... by labels that do not overlap


def test_a_transient_study_flags_an_erratic_rate_and_strict_exits_4(monkeypatch, capsys):
    """The issue's transient dtm3 order 4 errors (0.00531, 0.0115, 0.000698 %): a rate that falls below
    zero and swings is flagged as a steady row is, and --strict makes it exit 4."""
    from dtmgen.studies import rates, transient_refinement

    errors = [0.00531, 0.0115, 0.000698]
    steps = [math.log2(a / b) for a, b in zip(errors, errors[1:], strict=False)]
    row = {
        "method": "dtm3", "order": 4, "spacings": [0.25, 0.125, 0.0625], "errors": errors, "rates": steps,
        "integrators": ["taylor 8"] * 3, "warnings": [], "flagged": rates.flagged(errors, steps), "refused": False,
    }  # fmt: skip
    monkeypatch.setattr(
        transient_refinement, "verify_transient", lambda *a, **k: {"scene": "heat2d", "space": [row], "time": []}
    )
    argv = ["verify", "heat2d", "--methods", "dtm3", "--orders", "4", "--quiet"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "rates -1.11, 4.04 !" in out and "not converging" in out
    assert main([*argv, "--strict"]) == 4
