"""The error estimate of time-dependent solves (docs/estimates.md, "Time-dependent solves"), its guards
(a warning above 10 %, --strict, --no-estimate, a warning where no estimate can be made), its outputs
(JSON, the VTK time series, the printout), the adaptive steps it controls, and the progress of long
time loops."""

from __future__ import annotations

import json
import math
from importlib import resources

import numpy as np
import pytest

import dtmgen
from dtmgen.cli import main
from dtmgen.cli import progress as transient_cli
from dtmgen.drivers.transient import exact_at, integrate, space_operator, stability_limit
from dtmgen.options import SolveOptions, TimeOptions
from dtmgen.scene.loader import load_transient_scene, transient_from_toml
from tests.drivers.test_transient import HEAT, OPTIONS, WAVE  # space-exact scenes: the error is the integrator's

# The hostile probe's silent wrong answers: exit 0, error above 10 %, no warning, --strict exit 0.
PROBE_CASES = [
    ("wave1d --method dtm4 --order 4 --spacing 0.05 --integrator cn --steps 3", 86.2),
    ("wave1d --method dtm4 --order 4 --spacing 0.05 --integrator cn --steps 2", 164.0),
    ("advection_pulse --method dtm4 --order 4 --spacing 0.05 --integrator cn --steps 2", 91.5),
    ("advection_pulse --method dtm4 --order 2 --spacing 0.25 --steps 200", 138.0),
]


@pytest.fixture(autouse=True, scope="module")
def _module_cache(tmp_path_factory):
    """One module cache for this file's tests (the references of orders p + 1, p + 2 are generated once)."""
    return tmp_path_factory.mktemp("cache")


@pytest.fixture(autouse=True)
def _shared_cache(_module_cache, monkeypatch):
    monkeypatch.setenv("DTMGEN_CACHE", str(_module_cache))


def _semi_discrete(scene, op, dt: float) -> np.ndarray:
    """The space operator's solution at the stop time with a negligible time error (taylor 8, a
    quarter of ``dt`` or 0.9 of its limit)."""
    span = scene.time.stop - scene.time.start
    step = min(dt / 4, 0.9 * stability_limit(op, 8).limit)
    steps = math.ceil(span / step)
    return integrate(
        scene,
        OPTIONS.but(time=TimeOptions(integrator="taylor", time_order=8, steps=steps), estimate=False),
        operator=op,
    ).values


@pytest.mark.slow
@pytest.mark.parametrize(("command", "error"), PROBE_CASES)
def test_the_probes_silent_wrong_answers_warn_and_strict_exits_4(command, error, capsys, tmp_path):
    argv = ["solve", *command.split(), "--json", str(tmp_path / "r.json")]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert "warning: the estimated error at t = " in captured.err
    data = json.loads((tmp_path / "r.json").read_text())
    assert data["l2_error_percent"] == pytest.approx(error, rel=0.01)
    # the estimate sees the error: within a factor 2.5 (effectivities 0.44-1.02 on these, docs/estimates.md)
    assert 0.4 * error < data["estimated_error_percent"] < 2.5 * error
    assert data["estimated_error_percent"] > 10 and data["warnings"]
    assert f"(estimated {data['estimated_error_percent']:.3g} %: space" in captured.out
    assert main([*argv, "--strict"]) == 4
    assert "dtmgen: error (--strict): the estimated error" in capsys.readouterr().err


def test_without_exact_the_estimate_alone_is_printed_and_warns(tmp_path, capsys):
    text = resources.files("dtmgen.scenes").joinpath("wave1d.toml").read_text()
    text = text[: text.index("[exact]")]
    path = tmp_path / "wave_no_exact.toml"
    path.write_text(text)
    assert main(["solve", str(path), "--method", "dtm4", "--order", "4", "--spacing", "0.05", "--integrator", "cn",
                 "--steps", "3"]) == 0  # fmt: skip
    captured = capsys.readouterr()
    assert "estimated error at t = 2: 87.8 % (space" in captured.out
    assert "time 87.8 % by step halving" in captured.out
    assert "warning: the estimated error at t = 2 is 87.8 %" in captured.err
    assert "take more steps or a higher-order integrator (time)" in captured.err


def test_json_history_and_time_series_carry_the_estimate(tmp_path, capsys):
    import meshio

    argv = ["solve", "heat_source", "--method", "dtm4", "--order", "4", "--spacing", "0.125", "--steps", "40",
            "--integrator", "cn", "--json", str(tmp_path / "r.json"), "--vtk", str(tmp_path / "s.pvd")]  # fmt: skip
    assert main(argv) == 0
    out = capsys.readouterr().out
    data = json.loads((tmp_path / "r.json").read_text())
    record = data["estimate"]
    assert data["estimated_error_percent"] == pytest.approx(data["l2_error_percent"], rel=0.05)
    assert record["space"]["order"] == record["order"] == 6 and record["method"] == "dtm4"
    assert record["time"]["method"] == "step halving" and record["time"]["richardson_factor"] == pytest.approx(4 / 3)
    assert record["space_percent"] > 0 and record["time_percent"] > 0 and record["seconds"] > 0
    assert [r["order"] for r in record["space"]["references"]] == [6]  # p + 2, made: p + 1 not tried
    assert all("estimated_error_percent" in h for h in data["error_history"])
    # at the start only the Neumann edges' values differ (each operator completes them by its own fits)
    assert data["error_history"][0]["estimated_error_percent"] < 0.1 * data["estimated_error_percent"]
    assert data["error_history"][-1]["estimated_error_percent"] == data["estimated_error_percent"]
    assert "estimate" in data["timings"] and "estimated" in out
    series = sorted(tmp_path.glob("s_*.vtu"))
    last = meshio.read(series[-1])
    for name in ("u_estimate", "u_estimate_space", "u_estimate_time"):
        assert name in last.point_data
    total = last.point_data["u_estimate"]
    error = np.abs(last.point_data["u_error"])
    assert np.linalg.norm(total) == pytest.approx(np.linalg.norm(error), rel=0.05)  # per node, in the norm


def test_no_estimate_skips_it_and_says_so(capsys, tmp_path):
    argv = ["solve", *PROBE_CASES[3][0].split(), "--no-estimate", "--json", str(tmp_path / "r.json")]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert "(no error estimate: --no-estimate)" in captured.out and "estimate" not in captured.err
    data = json.loads((tmp_path / "r.json").read_text())
    assert data["estimated_error_percent"] is None and data["estimate"] is None


def test_a_part_that_cannot_be_made_is_a_warning(capsys):
    # 25 nodes: the references of orders 5 and 6 cannot be fitted; the time part still is
    argv = ["solve", "heat2d", "--method", "dtm4", "--order", "4", "--spacing", "0.25", "--integrator", "cn",
            "--steps", "2"]  # fmt: skip
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert "warning: no space error estimate: order 6:" in captured.err
    assert "(no error estimate: space: order 6:" in captured.out and "made: time 2.08 %" in captured.out
    assert main([*argv, "--strict"]) == 4


def test_the_time_part_is_the_integrators_error():
    """On a scene the space operator solves exactly, the space part is at rounding level and the time
    part is the true error, for every integrator."""
    from dtmgen.drivers.transient.estimate import richardson_factor

    scene = transient_from_toml(HEAT)
    op = space_operator(scene, OPTIONS)
    for integrator, order, steps in (("taylor", 2, 16), ("taylor", 4, 8), ("cn", None, 16), ("bdf2", None, 16)):
        r = integrate(
            scene,
            OPTIONS.but(time=TimeOptions(integrator=integrator, time_order=order, steps=steps), estimate=True),
            operator=op,
        )
        record = r.extra["estimate"]
        assert record["space_percent"] < 1e-2 * r.l2_error_percent  # the integrators differ on the two operators
        assert record["time_percent"] == pytest.approx(r.l2_error_percent, rel=0.02), integrator
        assert r.extra["estimated_error_percent"] == pytest.approx(r.l2_error_percent, rel=0.02)
    assert richardson_factor(2) == pytest.approx(4 / 3) and richardson_factor(4) == pytest.approx(16 / 15)


def test_the_space_part_against_the_semi_discrete_solution():
    """Space-dominated runs: the space part against the semi-discrete solution's true error."""
    for name, method, order, spacing, integrator, steps in (
        ("heat2d", "dtm3", 2, 0.125, "bdf2", 20),
        ("heat_source", "dtm4", 4, 0.125, "cn", 40),
        ("wave2d", "dtm4", 3, 0.1, "taylor", 100),
    ):
        scene = load_transient_scene(name)
        options = SolveOptions(method=method, order=order, spacing=spacing)
        op = space_operator(scene, options)
        r = integrate(
            scene, options.but(time=TimeOptions(integrator=integrator, steps=steps), estimate=True), operator=op
        )
        exact = exact_at(scene, r.nodes.points, scene.time.stop)
        semi = _semi_discrete(scene, op, r.dt)
        true_space = 100 * np.linalg.norm(semi - exact) / np.linalg.norm(exact)
        true_time = 100 * np.linalg.norm(r.values - semi) / np.linalg.norm(exact)
        assert r.extra["estimate"]["space_percent"] == pytest.approx(true_space, rel=0.1), name
        assert r.extra["estimate"]["time_percent"] == pytest.approx(true_time, rel=0.05), name
        assert 0.9 < r.extra["estimated_error_percent"] / r.l2_error_percent < 1.1, name


def test_a_reference_beyond_the_step_limit_takes_sub_steps():
    # heat2d order 2, dt = 1/60: within order 2's limit 0.0223, beyond order 4's 0.0096
    scene = load_transient_scene("heat2d")
    options = SolveOptions(method="dtm4", order=2, spacing=0.125)
    r = integrate(scene, options.but(time=TimeOptions(steps=3), estimate=True))
    assert r.integrator == "taylor"
    references = {e["order"]: e for e in r.extra["estimate"]["space"]["references"]}
    assert list(references) == [4] and references[4]["substeps"] == 2
    assert r.extra["estimated_error_percent"] == pytest.approx(r.l2_error_percent, rel=0.05)


def test_the_tolerance_bounds_the_time_estimate_at_the_stop_time():
    """taylor's adaptive steps: the time estimate at the stop time is within the tolerance, and on
    space-exact scenes so is the true error; the record says what the tolerance controls."""
    for text in (HEAT, WAVE):
        scene = transient_from_toml(text)
        op = space_operator(scene, OPTIONS)
        for tolerance in (1e-5, 1e-7):
            r = integrate(
                scene, OPTIONS.but(time=TimeOptions(tolerance=tolerance, time_order=4), estimate=False), operator=op
            )
            adaptive = r.extra["adaptive"]
            assert adaptive["time_estimate_percent"] <= 100 * tolerance
            assert r.l2_error_percent <= 100 * tolerance
            assert r.l2_error_percent == pytest.approx(adaptive["time_estimate_percent"], rel=0.02)
            assert "time estimate at the stop time" in adaptive["controls"] and adaptive["runs"] >= 1
            assert not r.extra["warnings"]


def test_a_missed_tolerance_repeats_the_run_and_warns_when_still_missed(monkeypatch):
    from dtmgen.drivers.transient import integration

    # taylor 2, tolerance 1e-3: the first run's steps (local errors per unit time) end at 0.21 %, above 0.1 %
    scene = transient_from_toml(HEAT)
    op = space_operator(scene, OPTIONS)
    r = integrate(scene, OPTIONS.but(time=TimeOptions(tolerance=1e-3, time_order=2), estimate=False), operator=op)
    assert r.extra["adaptive"]["runs"] == 2 and r.l2_error_percent <= 0.1 and not r.extra["warnings"]
    monkeypatch.setattr(integration, "ADAPTIVE_RUNS", 1)
    r = integrate(scene, OPTIONS.but(time=TimeOptions(tolerance=1e-3, time_order=2), estimate=False), operator=op)
    assert r.extra["adaptive"]["runs"] == 1 and r.l2_error_percent > 0.1
    assert any("above the tolerance 0.001 (0.1 %)" in w for w in r.extra["warnings"])


def test_python_front_door_estimates_and_strict_raises():
    options = SolveOptions(method="dtm4", order=4, spacing=0.05, time=dtmgen.TimeOptions(integrator="cn", steps=3))
    result = dtmgen.solve("wave1d", options)
    assert result.extra["estimated_error_percent"] > 80
    with pytest.raises(dtmgen.ResultWarning, match="estimated error at t = 2"):
        dtmgen.solve("wave1d", options.but(strict=True))
    quiet = dtmgen.solve("wave1d", options.but(estimate=False))
    assert "estimated_error_percent" not in quiet.extra and not quiet.extra["warnings"]


def test_long_time_loops_report_progress_when_stderr_is_not_a_terminal(monkeypatch, capsys):
    argv = [
        "solve",
        "heat2d",
        "--method",
        "dtm4",
        "--order",
        "4",
        "--spacing",
        "0.25",
        "--steps",
        "30",
        "--no-estimate",
    ]
    assert main(argv) == 0
    assert "of the way" not in capsys.readouterr().err  # a short run says nothing
    monkeypatch.setattr(transient_cli, "PROGRESS_FIRST", 0.0)
    monkeypatch.setattr(transient_cli, "PROGRESS_EVERY", 0.0)
    monkeypatch.setattr(transient_cli, "LONG_RUN", -1.0)
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "dtmgen: heat2d: stepping to t = 0.05 takes about" in err  # said once, up front
    assert err.count("takes about") == 1
    assert "% of the way, t = " in err and "left" in err


def test_the_step_times_kept_are_bounded(monkeypatch):
    from dtmgen.drivers.transient import integration, loop

    monkeypatch.setattr(loop, "TIMED_STEPS", 5)
    loops = []

    class Recorded(loop.TimeLoop):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            loops.append(self)

    monkeypatch.setattr(integration, "TimeLoop", Recorded)
    r = integrate(
        transient_from_toml(HEAT), OPTIONS.but(time=TimeOptions(steps=40, integrator="taylor"), estimate=False)
    )
    assert r.steps == 40 and r.timings["step"] > 0
    assert len(loops) == 1 and len(loops[0].step_times) == 5


def test_growth_every_order_shares_is_the_equations_and_not_warned():
    """fisher1d's operator grows (the reaction's linear part: an eigenvalue near +1) at the same rate at
    orders 4 and 6: a note, not a warning; wave2d's spurious mode at order 4 differs at order 6 (0.23
    against 2.1): still a warning."""
    fisher = load_transient_scene("fisher1d")
    options = SolveOptions(method="dtm4", order=4, spacing=0.5)
    r = integrate(fisher, options.but(time=TimeOptions(steps=400), estimate=True))
    assert not r.extra["warnings"]
    assert "as that of order 6 does: the equation's own growth" in r.extra["notes"][0]
    assert any(
        "growing mode" in w
        for w in integrate(fisher, options.but(time=TimeOptions(steps=400), estimate=False)).extra["warnings"]
    )  # no references
    wave = load_transient_scene("wave2d")
    r = integrate(wave, SolveOptions(method="dtm4", order=4, spacing=0.1, time=TimeOptions(steps=100), estimate=True))
    assert any("growing mode (eigenvalue real part 0.23" in w for w in r.extra["warnings"])
    assert "notes" not in r.extra
