"""``dtmgen trade`` on a transient scene: the space axes and the time axes (integrators, taylor's
orders, step counts), the time fields of every run, the recommendation's rerun command, and the
time options refused on a steady scene (docs/trade.md, docs/transient.md)."""

import csv
import json

import pytest

from dtmgen.cli import main
from dtmgen.options import SolveOptions, TimeOptions
from dtmgen.studies.sweep import Config, OptionError, run_time
from dtmgen.studies.trade import grid, trade

HEAT = ["trade", "heat2d", "--methods", "dtm4", "--orders", "4", "--spacings", "1/8", "--params", "4"]
HEAT += ["--h-factors", "1", "--integrators", "taylor", "--steps", "8,32", "--time-orders", "2,4", "--workers", "1"]


@pytest.mark.slow
def test_trade_on_heat2d_sweeps_steps_and_orders_and_recommends_a_rerunnable_command(tmp_path, capsys):
    out = tmp_path / "trade"
    assert main([*HEAT, "--target", "0.1", "--out", str(out), "--quiet"]) == 0
    records = json.loads((out / "runs.json").read_text())
    assert len(records) == 4 and all(r["status"] == "solved" for r in records)
    seen = set()
    for r in records:
        for key in ("integrator", "time_order", "steps", "dt", "stop", "l2_error_percent", "wall", "timings"):
            assert r[key] is not None, key
        asked = r["config"]["time"]
        assert r["integrator"] == asked["integrator"] == "taylor"
        assert r["time_order"] == asked["time_order"] and r["steps"] == asked["steps"]
        assert r["dt"] == pytest.approx(0.05 / r["steps"]) and r["stop"] == 0.05
        assert "error_history" not in r  # kept out of runs.json; the rerun command's --json has it
        seen.add((r["time_order"], r["steps"]))
    assert seen == {(2, 8), (2, 32), (4, 8), (4, 32)}
    error = {(r["time_order"], r["steps"]): r["l2_error_percent"] for r in records}
    assert error[(2, 8)] > 3 * error[(2, 32)]  # the time error of taylor 2 falls with the step
    assert error[(4, 32)] == pytest.approx(error[(4, 8)], rel=0.01)  # taylor 4: the space error is left
    with (out / "runs.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert {"integrator", "time_order", "steps", "dt", "stepping_s"} <= set(rows[0])
    assert (out / "pareto.png").is_file()
    rec = json.loads((out / "recommendation.json").read_text())
    ok = [r for r in records if r["l2_error_percent"] <= 0.1]
    assert rec["l2_error_percent"] <= 0.1 and rec["time_s"] == pytest.approx(min(map(run_time, ok)))
    for option in ("--steps", "--integrator", "--time-order"):
        assert option in rec["options"] and option in rec["command"]
    printed = capsys.readouterr().out
    assert "integrator" in printed and "fastest to 0.1 %" in printed
    # the recommended command reruns the configuration with the same error
    rerun = main(["solve", "heat2d", *rec["options"], "--json", str(tmp_path / "again.json")])
    assert rerun == 0
    again = json.loads((tmp_path / "again.json").read_text())
    assert again["l2_error_percent"] == pytest.approx(rec["l2_error_percent"], rel=1e-9)
    assert again["steps"] == rec["steps"] and again["time_order"] == rec["time_order"]


@pytest.mark.parametrize(
    "argv,option",
    [
        (["--steps", "10,20"], "--steps"),
        (["--integrators", "cn"], "--integrators"),
        (["--time-orders", "4"], "--time-orders"),
    ],
)
def test_time_options_on_a_steady_scene_are_refused_naming_the_option(argv, option, tmp_path, capsys):
    out = tmp_path / "trade"
    assert main(["trade", "poisson2d", *argv, "--out", str(out), "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert f"{option} applies to transient scenes" in err and "'poisson2d' is steady" in err
    assert not out.exists()


@pytest.mark.parametrize(
    "scene,axes,words",
    [
        ("heat2d", {"time_orders": (9,)}, "time-orders: 9 refused; taylor's orders are 1-8"),
        ("heat2d", {"integrators": ("cn",), "time_orders": (4,)}, "time-orders: the orders of taylor"),
        ("heat2d", {"integrators": ("rk4",)}, "integrators: unknown 'rk4'"),
        ("heat2d", {"steps": (0,)}, "steps: 0 refused"),
        ("heat2d", {"methods": ("dtm4", "dtm1")}, "methods: dtm1 .* use dtm3, dtm4 or ssph"),
        ("wave1d", {"integrators": ("bdf2",)}, "integrators: bdf2 is for equations of first order in time"),
    ],
)
def test_bad_time_axes_are_refused_before_any_cluster(scene, axes, words, tmp_path):
    with pytest.raises(OptionError, match=words):
        trade(scene, tmp_path / "t", None, None, None, False, progress=False, **axes)
    assert list(tmp_path.iterdir()) == []


def test_the_grid_runs_an_implicit_integrator_once_at_its_order_and_steady_keys_are_unchanged():
    time = {"integrators": ("auto", "cn"), "time_orders": (4, 8), "steps": (20, 40)}
    configs = grid("heat2d", ("dtm4",), (4,), (0.25,), ("rsgf",), (4.0,), (1.0,), time=time)
    assert sorted((c.options.time.integrator, c.options.time.time_order, c.options.time.steps) for c in configs) == [
        ("auto", 4, 20),
        ("auto", 4, 40),
        ("auto", 8, 20),
        ("auto", 8, 40),
        ("cn", 2, 20),
        ("cn", 2, 40),
    ]
    assert configs[0].solve_options()[-4:] == ["--steps", "20", "--time-order", "4"]  # auto: the default
    steady = Config("poisson2d", SolveOptions(method="dtm4", order=4, spacing=0.5))
    assert steady.solve_options() == ["--method", "dtm4", "--order", "4", "--spacing", "0.5"]
    # the key is the configuration's: equal options give equal keys (a resumed sweep skips them), others not
    assert steady.key == Config("poisson2d", SolveOptions(method="dtm4", order=4, spacing=0.5)).key
    assert steady.key != Config("poisson2d", SolveOptions(method="dtm4", order=4, spacing=0.25)).key
    assert "--steps" not in steady.solve_options()


def test_a_taylor_step_beyond_its_limit_is_recorded_as_refused_with_the_time_options():
    from dtmgen.studies.sweep import run_config

    stepping = TimeOptions(integrator="taylor", time_order=4, steps=2)
    config = Config("heat2d", SolveOptions(method="dtm4", order=4, spacing=0.125, time=stepping))
    record = run_config(config)
    assert record["status"] == "refused" and "beyond the explicit stability limit" in record["reason"]
    assert record["options"][-6:] == ["--steps", "2", "--integrator", "taylor", "--time-order", "4"]
    assert record["config"]["time"]["integrator"] == "taylor"
