"""``dtmgen continue`` writes its branch as it goes, resumes it, and writes what it computed when a
step fails (exit status 3 with the reason)."""

from __future__ import annotations

import json

import pytest

from dtmgen.cli import main
from dtmgen.drivers import continuation
from dtmgen.outputs.branch import STATE, BranchWriter

BRATU = [
    "continue",
    "bratu1d",
    "--parameter",
    "lam",
    "--start",
    "0",
    "--stop",
    "10",
    "--order",
    "4",
    "--spacing",
    "0.1",
    "--max-norm",
    "3",
    "--quiet",
]


def _points(folder) -> list[dict]:
    return json.loads((folder / "branch.json").read_text())["points"]


@pytest.fixture
def every_point(monkeypatch):
    monkeypatch.setattr(BranchWriter, "WRITE_SPACING", 0.0)  # no throttle: a write after every point


def test_a_failing_corrector_writes_the_points_before_it_and_exits_3(tmp_path, monkeypatch, capsys):
    real, calls = continuation._Corrector.correct, []

    def failing_after_six(self, point, ds):
        calls.append(ds)
        return real(self, point, ds) if len(calls) <= 6 else None  # then every halving fails too

    monkeypatch.setattr(continuation._Corrector, "correct", failing_after_six)
    out = tmp_path / "branch"
    assert main([*BRATU, "--out", str(out)]) == 3
    err = capsys.readouterr().err
    step = int(err.split("continuation step ")[1].split()[0])
    assert err.startswith("dtmgen: error: continuation step") and "the corrector did not converge" in err
    record = json.loads((out / "branch.json").read_text())
    assert step > 1 and len(record["points"]) == step  # every point before the failing step
    assert record["failure"].startswith(f"continuation step {step}")
    assert record["stopped"] == f"failed after {step} points"
    assert (out / "branch.png").is_file() and (out / "branch.csv").read_text().count("\n") == step + 1
    assert (out / STATE).is_file()


def test_the_branch_is_on_disk_after_every_point(tmp_path, monkeypatch, every_point):
    out = tmp_path / "branch"
    seen = []

    def spy(self, branch, state):
        seen.append(len(branch.points))
        real(self, branch, state)
        assert len(_points(out)) == len(branch.points)  # written before the next point is computed

    real = BranchWriter.__call__
    monkeypatch.setattr(BranchWriter, "__call__", spy)
    assert main([*BRATU, "--out", str(out)]) == 0
    assert seen == list(range(1, len(seen) + 1)) and len(seen) == len(_points(out))


@pytest.mark.slow
def test_a_killed_run_keeps_its_points_and_resumes_to_the_same_branch(tmp_path, monkeypatch, every_point):
    whole = tmp_path / "whole"
    assert main([*BRATU, "--out", str(whole)]) == 0
    killed = tmp_path / "killed"

    def kill_at_point_5(point, number):
        if number == 5:
            raise KeyboardInterrupt  # what a kill leaves: the files written before it

    import dtmgen.cli

    real = dtmgen.drivers.continuation.continue_branch

    def with_kill(*args, **kwargs):
        return real(*args, **{**kwargs, "progress": kill_at_point_5})

    monkeypatch.setattr(dtmgen.drivers.continuation, "continue_branch", with_kill)
    assert main([*BRATU, "--out", str(killed)]) == 130  # interrupted: one line, exit 130
    assert len(_points(killed)) == 5 and json.loads((killed / "branch.json").read_text())["stopped"].startswith(
        "running"
    )
    monkeypatch.setattr(dtmgen.drivers.continuation, "continue_branch", real)
    assert main([*BRATU, "--out", str(killed), "--resume"]) == 0
    a, b = json.loads((whole / "branch.json").read_text()), json.loads((killed / "branch.json").read_text())
    assert [p["parameter"] for p in a["points"]] == [p["parameter"] for p in b["points"]]  # bit for bit
    assert a["folds"] == b["folds"] and b["stopped"] == a["stopped"] == "norm_inf passed 3"


def test_resume_refuses_other_settings_and_a_missing_branch(tmp_path, capsys):
    out = tmp_path / "branch"
    assert main([*BRATU, "--max-steps", "3", "--out", str(out)]) == 0
    other = [a if a != "10" else "9" for a in BRATU]
    assert main([*other, "--out", str(out), "--resume"]) == 2
    assert "they differ in: stop" in capsys.readouterr().err
    assert main([*BRATU, "--out", str(tmp_path / "empty"), "--resume"]) == 2
    assert "there is no branch to resume" in capsys.readouterr().err


def test_resuming_a_finished_branch_computes_nothing(tmp_path, capsys):
    out = tmp_path / "branch"
    args = [
        "continue",
        "bratu1d",
        "--parameter",
        "lam",
        "--start",
        "0",
        "--stop",
        "2",
        "--order",
        "4",
        "--spacing",
        "0.1",
        "--quiet",
        "--out",
        str(out),
    ]
    assert main(args) == 0
    before = _points(out)
    assert main([*args, "--resume"]) == 0
    assert _points(out) == before and "lam reached 2" in capsys.readouterr().out


@pytest.mark.slow
def test_the_probe_case_writes_its_266_points_and_the_fold(tmp_path, capsys):
    out = tmp_path / "branch"
    code = main(
        [
            "continue",
            "bratu1d",
            "--parameter",
            "lam",
            "--start",
            "0",
            "--stop",
            "10",
            "--order",
            "6",
            "--spacing",
            "0.05",
            "--max-steps",
            "100000",
            "--max-norm",
            "1000000",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert code == 3
    record = json.loads((out / "branch.json").read_text())
    assert len(record["points"]) > 250 and record["failure"]
    assert len(record["folds"]) == 1 and abs(record["folds"][0]["parameter"] - 3.5138306) < 1e-6


@pytest.mark.slow
def test_a_kill_between_the_branch_and_its_state_resumes_to_the_same_branch(tmp_path, monkeypatch, every_point):
    whole = tmp_path / "whole"
    assert main([*BRATU, "--out", str(whole)]) == 0
    from dtmgen.outputs import branch as outputs

    real, writes = outputs.write_atomic_with, []

    def killed_at_the_sixth_state(path, write, **kwargs):
        writes.append(path)
        if len(writes) == 6:
            raise KeyboardInterrupt  # branch.json holds 6 points, the state still the 5th's
        return real(path, write, **kwargs)

    monkeypatch.setattr(outputs, "write_atomic_with", killed_at_the_sixth_state)
    out = tmp_path / "killed"
    assert main([*BRATU, "--out", str(out)]) == 130  # interrupted: one line, exit 130
    assert len(_points(out)) == 6
    monkeypatch.setattr(outputs, "write_atomic_with", real)
    assert main([*BRATU, "--out", str(out), "--resume"]) == 0
    assert _points(out) == _points(whole)
