"""The command line under interruption, a closed pipe and a refused cache: one line, the documented exit status."""

import os
import signal
import subprocess
import sys
import time

import pytest

from dtmgen.cli import main


def _default_sigint() -> None:
    """A shell without job control starts its background commands with SIGINT ignored, which their
    children inherit (a CI script run with ``&``): the command under test gets the default back."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _dtmgen(*argv, **kwargs):
    return subprocess.Popen(
        [sys.executable, "-m", "dtmgen", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_default_sigint,
        **kwargs,
    )


def _wait_for(path, proc, timeout: float = 120.0) -> None:
    """Until ``path`` exists (the command is at work: past Python's start-up and its imports, which a
    loaded machine can stretch to seconds), then a little longer."""
    deadline = time.monotonic() + timeout
    while not path.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)


@pytest.mark.slow
def test_ctrl_c_exits_130_with_one_line_and_no_traceback(tmp_path):
    env = {**os.environ, "DTMGEN_CACHE": str(tmp_path / "cache")}
    # about 10 s of work at spacing 0.01 (3.6 x 10^5 nodes), so the signal lands while it runs
    proc = _dtmgen("solve", "poisson2d", "--method", "dtm4", "--order", "8", "--spacing", "0.01", env=env)
    _wait_for(tmp_path / "cache", proc)  # the cache is made when the module is generated: the solve is at work
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, (out, err)
    assert err.strip().splitlines() == ["dtmgen: interrupted"]


def test_a_closed_pipe_is_quiet(tmp_path):
    proc = _dtmgen("scenes")
    proc.stdout.close()  # `dtmgen scenes | head -0`: the reader has left before the first line
    err = proc.stderr.read()
    proc.wait(timeout=60)
    assert "Traceback" not in err and "BrokenPipeError" not in err
    assert proc.returncode == 0


def test_a_cache_folder_others_can_write_to_is_refused_with_status_2(tmp_path, monkeypatch, capsys):
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    monkeypatch.setenv("DTMGEN_CACHE", str(shared))
    assert main(["solve", "bvp1d", "--method", "dtm3", "--spacing", "0.25", "--no-estimate"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dtmgen: error:") and "cache" in err


@pytest.mark.slow
def test_ctrl_c_at_the_terminal_ends_a_sweep_and_its_workers_quietly(tmp_path):
    """A terminal sends SIGINT to the whole process group: the sweep's workers ignore it, the sweep exits 130."""
    env = {**os.environ, "DTMGEN_CACHE": str(tmp_path / "cache")}
    spacings = "0.25,0.125,0.0625,0.03125"  # a sweep of minutes, which the Ctrl-C ends
    argv = ["trade", "poisson2d", "--methods", "dtm3,dtm4", "--orders", "2,4,6,8", "--spacings", spacings]
    proc = _dtmgen(
        *argv, "--out", str(tmp_path / "trade"), "--quiet", "--workers", "2", env=env, start_new_session=True
    )
    _wait_for(tmp_path / "cache", proc)
    while proc.poll() is None:  # a Ctrl-C in the second the cluster takes to start is not seen: press again
        os.killpg(proc.pid, signal.SIGINT)
        time.sleep(0.5)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, (out, err)
    assert err.strip().splitlines() == ["dtmgen: interrupted"]
