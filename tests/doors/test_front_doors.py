"""The command line's front doors: option checks, solve's summary and warnings, verify's flags,
trade and stability refusals, the scene catalogue, progress and the reproduction's stable output."""

import io
import json

import pytest

from dtmgen.cli import main

SOLVE = ["solve", "poisson2d", "--method", "dtm3", "--order", "2", "--spacing", "0.5"]


def _usage_error(argv, capsys) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    return capsys.readouterr().err


# --- solve: every numeric option is checked when parsed -----------------------------------------


@pytest.mark.parametrize(
    "option,value",
    [
        ("--h-factor", "0"),
        ("--h-factor", "-1"),
        ("--h-factor", "nan"),
        ("--h-factor", "inf"),
        ("--rho", "0"),
        ("--rho", "-2"),
        ("--rho", "inf"),
        ("--jitter", "0.5"),
        ("--jitter", "-0.1"),
        ("--jitter", "nan"),
        ("--order", "0"),
        ("--order", "-1"),
        ("--terms", "0"),
    ],
)
def test_solve_refuses_a_bad_number_naming_the_option(option, value, capsys):
    err = _usage_error([*SOLVE, f"{option}={value}"], capsys)
    assert f"argument {option}:" in err and repr(value) in err
    assert "Traceback" not in err


def test_solve_refuses_a_bad_shape_parameter_and_node_count(capsys):
    argv = ["solve", "poisson2d", "--method", "dtm1", "--order", "2", "--spacing", "0.5", "--kernel", "wendland-c2"]
    assert "argument --shape-d:" in _usage_error([*argv, "--shape-d", "0"], capsys)
    err = _usage_error(["solve", "poisson2d", "--method", "dtm3", "--order", "2", "--nodes", "0"], capsys)
    assert "argument --nodes:" in err


def test_solve_order_defaults_to_generates_rule(capsys):
    assert main(["solve", "poisson2d", "--method", "dtm3", "--spacing", "1"]) == 0
    assert "dtm3 order 2 " in capsys.readouterr().out  # the PDE's order, at least 2


@pytest.mark.slow
def test_solve_summary_names_the_kernel_parameter_and_the_local_work(capsys):
    assert main(SOLVE) == 0
    out = capsys.readouterr().out
    assert "kernel rsgf (rho = 4, h = 1 x spacing)" in out
    timings = next(line for line in out.splitlines() if "timings:" in line)
    assert "local work " in timings and "(kernel " in timings and ", assembly " in timings
    assert "assemble" not in timings
    assert (
        main(["solve", "poisson2d", "--method", "dtm1", "--order", "2", "--spacing", "1"] + ["--kernel", "wu-c2"]) == 0
    )
    assert "kernel wu-c2 (shape d = " in capsys.readouterr().out


def test_solve_keeps_the_json_timing_keys(tmp_path):
    assert main([*SOLVE, "--json", str(tmp_path / "r.json")]) == 0
    data = json.loads((tmp_path / "r.json").read_text())
    assert {"kernel", "local_solve", "assembly", "assemble", "solve", "total"} <= set(data["timings"])
    assert data["warnings"] == []


@pytest.mark.parametrize("grid", [["--spacing", "100"], ["--nodes", "4"]])
def test_solve_warns_when_every_node_is_a_dirichlet_node(grid, tmp_path, capsys):
    path = tmp_path / "r.json"
    assert main(["solve", "poisson2d", "--method", "dtm3", "--order", "2", *grid, "--json", str(path)]) == 0
    warning = "every node is a boundary node with a Dirichlet condition; nothing was solved: refine the spacing"
    assert f"warning: {warning}" in capsys.readouterr().err
    assert json.loads(path.read_text())["warnings"] == [warning]


# --- verify ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "argv,option",
    [
        (["--methods", "dtm9"], "--methods"),
        (["--methods", "ssph,foo"], "--methods"),
        (["--orders", "0"], "--orders"),
        (["--orders", "2,x"], "--orders"),
        (["--levels", "1"], "--levels"),
        (["--spacing", "0"], "--spacing"),
    ],
)
def test_verify_refuses_bad_options_before_solving(argv, option, capsys):
    err = _usage_error(["verify", "poisson2d", *argv], capsys)
    assert f"argument {option}:" in err and "Traceback" not in err


def test_verify_library_call_checks_its_options_first():
    from dtmgen.studies.sweep import OptionError
    from dtmgen.studies.verify import verify

    with pytest.raises(OptionError, match="dtm9.*ssph, dtm1, dtm2, dtm3, dtm4"):
        verify("poisson2d", ["dtm9"], [2])
    with pytest.raises(OptionError, match="orders"):
        verify("poisson2d", ["dtm3"], [0])
    with pytest.raises(OptionError, match="levels"):
        verify("poisson2d", ["dtm3"], [2], levels=1)


def test_verify_labels_spacings_and_takes_a_starting_spacing(capsys):
    argv = ["verify", "poisson2d", "--methods", "dtm4", "--orders", "2", "--levels", "2", "--spacing", "0.5"]
    assert main([*argv, "--quiet"]) == 0
    captured = capsys.readouterr()
    assert "spacing=0.5 " in captured.out and "spacing=0.25 " in captured.out and "h=" not in captured.out
    assert captured.err == ""  # --quiet: no progress


def test_verify_progress_is_plain_lines_off_a_terminal(capsys):
    assert main(["verify", "poisson2d", "--methods", "dtm4", "--orders", "2", "--levels", "2", "--spacing", "1"]) == 0
    err = capsys.readouterr().err
    assert "\r" not in err and err.count("\n") == 2 and "[2/2 solves]" in err


def test_verify_help_describes_every_option():
    import argparse

    from dtmgen.cli import _parser

    commands = next(a for a in _parser()._actions if isinstance(a, argparse._SubParsersAction))
    actions = [a for a in commands.choices["verify"]._actions if a.dest != "help"]
    assert {"--methods", "--orders", "--levels", "--spacing", "--strict", "--quiet"} <= {
        s for a in actions for s in a.option_strings
    }
    assert all(a.help for a in actions), [a.dest for a in actions if not a.help]


def test_verify_with_every_row_refused_exits_3(capsys):
    assert main(["verify", "bvp1d", "--methods", "dtm3", "--orders", "1", "--levels", "2", "--quiet"]) == 3
    err = capsys.readouterr().err
    assert "no run of the study solved" in err


def test_verify_with_some_rows_refused_warns_and_strict_exits_4(capsys):
    argv = ["verify", "bvp1d", "--methods", "dtm3", "--orders", "1,2", "--levels", "2", "--quiet"]
    assert main(argv) == 0  # dtm3 order 2 solved: the study is not "nothing solved"
    assert "warning: refused at every level: dtm3 order 1 (the other rows solved)" in capsys.readouterr().err
    assert main([*argv, "--strict"]) == 4
    assert "error (--strict): refused at every level: dtm3 order 1" in capsys.readouterr().err


MMS = """
name = "mms"
coordinates = ["x", "y"]
fields = ["u"]
equations = ["diff(u, x, 2) + diff(u, y, 2) + u = exp(x)*sin(y)"]
[domain]
kind = "box"
bounds = [[0, 1], [0, 1]]
[[boundary]]
where = "all"
kind = "dirichlet"
field = "u"
value = "exp(x)*sin(y)"
[exact]
u = "exp(x)*sin(y)"
"""


def test_verify_marks_a_method_that_does_not_converge_and_strict_exits_4(tmp_path, capsys):
    # DTM-I is inconsistent where supports are cut by the boundary when the PDE has a zeroth-order
    # term (tests/test_runtime_solve.py): its error does not decrease
    scene = tmp_path / "mms.toml"
    scene.write_text(MMS)
    argv = ["verify", str(scene), "--methods", "dtm1,dtm3", "--orders", "2", "--spacing", "0.2", "--quiet"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: line for line in out.splitlines() if line.startswith(("dtm1", "dtm3"))}
    assert "| ! |" in rows["dtm1"] and "| ! |" not in rows["dtm3"]
    assert "falling by more than 1.5 between levels, or going up and down by more than 1.5: this method is not" in out
    assert main([*argv, "--strict"]) == 4


def test_flagged_rates():
    from dtmgen.studies.verify import flagged

    assert not flagged([4.0, 1.0, 0.25], [2.0, 2.0])
    assert flagged([4.0, 5.0, 1.0], [-0.32, 2.32])  # negative
    assert flagged([64.0, 1.0, 0.5], [6.0, 1.0])  # erratic
    assert not flagged([1e-11, 1e-10, 1e-9], [-3.3, -3.3])  # rounding floor: no verdict
    assert flagged([1.0, 0.1, 0.01, 1e-4], [3.75, 2.70, 9.17])  # down and up (dtm2 at order 6)
    assert not flagged([1.0, 5e-3, 1e-5], [7.70, 9.20])  # climbing to its asymptote (dtm4, diffusion2d order 6)
    assert not flagged([1.0, 0.4, 0.03, 0.002], [1.29, 3.68, 3.91])


# --- trade and stability: options checked before the first run, nothing written ------------------


@pytest.mark.parametrize(
    "argv,option",
    [
        (["--methods", "foo"], "--methods"),
        (["--kernels", "gauss"], "--kernels"),
        (["--orders", "0"], "--orders"),
        (["--spacings", "0,1"], "--spacings"),
        (["--params", "-4"], "--params"),
        (["--h-factors", "0"], "--h-factors"),
        (["--h-factors", "nan"], "--h-factors"),
        (["--target", "0"], "--target"),
        (["--workers", "0"], "--workers"),
    ],
)
def test_trade_refuses_bad_options_and_writes_nothing(argv, option, tmp_path, capsys):
    out = tmp_path / "trade"
    err = _usage_error(["trade", "poisson2d", *argv, "--out", str(out)], capsys)
    assert f"argument {option}:" in err
    assert not out.exists()


def test_trade_names_the_allowed_values(capsys):
    assert "choose from ssph,dtm1,dtm2,dtm3,dtm4" in _usage_error(["trade", "poisson2d", "--methods", "foo"], capsys)
    assert "rsgf" in _usage_error(["trade", "poisson2d", "--kernels", "gauss"], capsys)


def test_trade_and_stability_library_calls_check_axes_before_any_cluster(tmp_path):
    from dtmgen.studies.stability import stability
    from dtmgen.studies.sweep import OptionError
    from dtmgen.studies.trade import trade

    for axes in ({"methods": ("foo",)}, {"orders": (0,)}, {"kernels": ("gauss",)}, {"h_factors": (-1.0,)}):
        with pytest.raises(OptionError):
            trade("poisson2d", tmp_path / "t", None, None, None, False, progress=False, **axes)
    with pytest.raises(OptionError, match="foo.*ssph"):
        stability("poisson2d", tmp_path / "s", methods=("foo",))
    assert list(tmp_path.iterdir()) == []


def test_stability_refuses_an_unknown_method_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "d"
    err = _usage_error(["stability", "poisson2d", "--methods", "foo", "--out", str(out)], capsys)
    assert "argument --methods:" in err and "ssph" in err
    assert not out.exists()


def test_pareto_plot_is_not_drawn_without_a_solved_run(tmp_path):
    from dtmgen.studies.trade import pareto_plot

    refused = [{"status": "refused", "method": "dtm3", "timings": {}}]
    assert pareto_plot(refused, tmp_path / "pareto.png") is None
    assert not (tmp_path / "pareto.png").exists()


@pytest.mark.slow
def test_trade_that_solves_nothing_says_so_and_exits_non_zero(tmp_path, capsys):
    out = tmp_path / "trade"
    argv = ["trade", "poisson2d", "--methods", "dtm3", "--kernels", "linear", "--orders", "2", "--spacings", "1"]
    argv += ["--params", "4", "--h-factors", "1", "--workers", "1", "--out", str(out), "--quiet"]
    assert main(argv) == 3
    captured = capsys.readouterr()
    assert "no run solved" in captured.err and "no continuous first derivative" in captured.err
    assert not (out / "pareto.png").exists() and (out / "runs.json").is_file()


# --- progress -------------------------------------------------------------------------------------


class _Stream(io.StringIO):
    def __init__(self, tty: bool):
        super().__init__()
        self.tty = tty

    def isatty(self):
        return self.tty


def test_progress_redraws_in_place_only_on_a_terminal():
    from dtmgen.studies.sweep import Progress

    tty, log, quiet = _Stream(True), _Stream(False), _Stream(True)
    for stream, enabled in ((tty, True), (log, True), (quiet, False)):
        show = Progress(enabled, stream)
        show("[1/2 runs]")
        show("[2/2 runs]")
        show.close()
    assert tty.getvalue().startswith("\r[1/2 runs]") and tty.getvalue().endswith("\n")
    assert log.getvalue() == "[1/2 runs]\n[2/2 runs]\n"
    assert quiet.getvalue() == ""


@pytest.mark.parametrize("command", ["reproduce", "trade", "stability", "verify"])
def test_long_commands_take_quiet(command, capsys):
    with pytest.raises(SystemExit):
        main([command, "--help"])
    assert "--quiet" in capsys.readouterr().out


# --- scenes ---------------------------------------------------------------------------------------


def test_scenes_lists_each_shipped_scene_with_its_description(capsys):
    from dtmgen.scene import shipped_scene_names

    assert main(["scenes"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == list(shipped_scene_names())
    endings = ("(exact solution)", "(no exact solution)", "(eigenproblem, exact eigenvalues)")
    assert all(line.endswith(endings) for line in lines)
    assert next(line for line in lines if line.startswith("membrane_disk ")).endswith(endings[2])
    poisson = next(line for line in lines if line.startswith("poisson2d "))
    assert "T_xx + T_yy = -2 sin(x) cos(y)" in poisson and poisson.endswith("(exact solution)")


def test_scene_catalog_without_a_description(tmp_path):
    from dtmgen.scene.catalog import shipped_catalog, summarise_scene_file

    path = tmp_path / "bare.toml"
    path.write_text(MMS.replace('[exact]\nu = "exp(x)*sin(y)"\n', "").replace('name = "mms"', 'name = "bare"'))
    entry = summarise_scene_file(path)
    assert (entry.name, entry.description, entry.has_exact, entry.domain_kind) == ("bare", None, False, "box")
    assert entry.line() == "bare  box domain, 1 equation  (no exact solution)"
    kinds = {e.name: e.domain_kind for e in shipped_catalog()}
    assert kinds["kirsch"] == "difference" and kinds["poisson2d"] == "box"


# --- reproduce ------------------------------------------------------------------------------------


def test_reproduce_progress_names_a_scene_object():
    from dtmgen.api import as_scene
    from dtmgen.studies.reproduce import _run

    labels = []
    from dtmgen import SolveOptions

    err, _ = _run(labels.append, as_scene("poisson2d"), SolveOptions(method="dtm3", order=2, spacing=1.0))
    assert err is not None and labels == ["poisson2d dtm3 rsgf"]


def test_reproduction_cells_at_the_rounding_floor_are_written_as_a_bound():
    from dtmgen.studies.reproduce import Cell, Table, render_markdown

    table = Table(
        "t",
        "T",
        ("a", "b", "c"),
        {"DTM-III": [Cell(2.38e-11, 3.6e-12), Cell(6.5e-13, 1.6e-06), Cell(1.046, 1.046)]},
        "s",
    )
    row = render_markdown(table).splitlines()[-1]
    assert row.startswith("| DTM-III | < 1e-08 / 3.60e-12 (-) | < 1e-08 / 1.60e-06 (< 0.00625) | 1.046 / 1.046 (1.000)")


@pytest.mark.slow
def test_reproduce_writes_the_committed_tables(tmp_path, capsys):
    """docs/reproduction.md carries no time and no machine, so a rerun (make demo) leaves it as it was:
    the tables recomputed here are the committed ones, byte for byte, and every figure they show is drawn."""
    import re

    from dtmgen.studies.reproduce import main as reproduce
    from tests.conftest import ROOT

    reproduce(out=tmp_path, quiet=True)
    text = (tmp_path / "reproduction.md").read_text()
    assert "CI-class" not in text and " s on " not in text
    assert text == (ROOT / "docs" / "reproduction.md").read_text()
    figures = set(re.findall(r"\(figures/([\w.-]+\.png)\)", text))
    assert figures and figures <= {p.name for p in (tmp_path / "figures").iterdir()}
    assert all((tmp_path / "figures" / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for f in figures)
    assert "solves in" in capsys.readouterr().err  # the time goes to the terminal


def test_a_refusal_in_a_refinement_study_keeps_its_parenthesis_whole():
    from dtmgen.studies.verify import _reason

    message = "the local system has condition number 2.3e+15 (limit 1e+12; it is rank-deficient); increase rho"
    assert _reason(message) == "the local system has condition number 2.3e+15 (limit 1e+12; it is rank-deficient)"
    assert _reason("too few neighbours; widen the support") == "too few neighbours"
