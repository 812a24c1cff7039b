"""``dtmgen adapt``: the outputs of a run that reaches its target (exit 0), one that does not
(exit 3, the history and the best result written, the message saying the error reached and what
to try), and the refusals (exit 2, before any solve)."""

import json

import meshio
import pytest

from dtmgen.cli import main

ADAPT = ["adapt", "lshape_corner", "--order", "2", "--spacing", "0.125", "--solver", "superlu", "--quiet"]


@pytest.mark.slow
def test_adapt_writes_every_output_and_exits_0_at_the_target(tmp_path, capsys):
    out = tmp_path / "run"
    assert main([*ADAPT, "--target", "0.02", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "best:" in printed and "uniform grids:" in printed and "the estimated error reached" in printed
    history = json.loads((out / "history.json").read_text())
    assert history[-1]["estimated_error_percent"] <= 0.02
    assert (out / "history.csv").read_text().splitlines()[0].startswith("iteration,nodes,estimated_error_percent")
    result = json.loads((out / "result.json").read_text())
    assert result["nodes"] == history[-1]["nodes"] and result["estimated_error_percent"] <= 0.02
    mesh = meshio.read(out / "result.vtu")
    assert "u_estimate" in mesh.point_data and len(mesh.points) == result["nodes"]
    for name in ("convergence.png", "nodes.png", "uniform.json", "uniform.csv", "adapt.json"):
        assert (out / name).stat().st_size > 0


@pytest.mark.slow
def test_adapt_exits_3_when_the_target_is_not_reached_and_keeps_what_it_has(tmp_path, capsys):
    out = tmp_path / "run"
    code = main([*ADAPT, "--target", "1e-9", "--max-nodes", "2500", "--no-uniform", "--out", str(out)])
    assert code == 3
    err = capsys.readouterr().err
    assert "target not reached: the estimated error reached" in err and "--max-nodes" in err
    assert json.loads((out / "history.json").read_text())
    assert (out / "result.json").exists() and (out / "result.vtu").exists()


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--target", "0"], "target must be a positive percentage"),
        (["--target", "-1"], "target must be a positive percentage"),
        (["--target", "1", "--max-nodes", "10"], "node budget 10 is below"),
        (["--target", "1", "--method", "dtm1"], "dtm1"),
        (["--target", "1", "--theta", "0"], "theta must be a fraction"),
    ],
)
def test_adapt_refuses_bad_input_with_exit_2(tmp_path, capsys, arguments, message):
    out = tmp_path / "run"
    assert main([*ADAPT, *arguments, "--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not (out / "history.json").exists()


@pytest.mark.parametrize(
    ("scene", "message"), [("bratu2d", "nonlinear"), ("heat2d", "transient"), ("biharmonic2d", "fourth order")]
)
def test_adapt_refuses_scenes_it_cannot_adapt(tmp_path, capsys, scene, message):
    code = main(["adapt", scene, "--target", "1", "--spacing", "0.1", "--out", str(tmp_path / "run"), "--quiet"])
    assert code == 2
    assert message in capsys.readouterr().err


def test_adapt_needs_a_target(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["adapt", "lshape_corner"])
    assert exit_.value.code == 2
    assert "--target" in capsys.readouterr().err
