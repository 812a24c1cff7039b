"""The library's front door reads a cached scene as the command line does: a second
``dtmgen.solve("poisson2d", ...)`` (or of a scene file of the user's) in a fresh process does no
symbolic work and imports no SymPy, and gives the figures of the first."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from tests.conftest import SCENES

SOLVE = (
    "import sys, json, dtmgen; "
    "r = dtmgen.solve(sys.argv[1], dtmgen.SolveOptions(method='dtm4', order=4, spacing=float(sys.argv[2]), "
    "estimate=sys.argv[3] == 'estimate')); "
    "print(json.dumps({'sympy': 'sympy' in sys.modules, 'l2': r.l2_error_percent, "
    "'estimate': r.extra.get('estimated_error_percent'), 'values': r.values.ravel().tolist()}))"
)


def _library_run(cache, scene: str, spacing: float, estimate: bool) -> dict:
    env = dict(os.environ, DTMGEN_CACHE=str(cache))
    argv = [sys.executable, "-c", SOLVE, scene, str(spacing), "estimate" if estimate else "no"]
    out = subprocess.run(argv, capture_output=True, text=True, env=env, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_a_cached_shipped_scene_solves_without_sympy(tmp_path):
    first = _library_run(tmp_path / "cache", "poisson2d", 0.5, True)
    assert first["sympy"]  # generating the modules needs it
    second = _library_run(tmp_path / "cache", "poisson2d", 0.5, True)
    assert not second["sympy"]
    assert second["estimate"] is not None
    assert {k: v for k, v in second.items() if k != "sympy"} == {k: v for k, v in first.items() if k != "sympy"}


@pytest.mark.slow
def test_a_cached_scene_file_of_the_user_solves_without_sympy(tmp_path):
    scene = tmp_path / "mine.toml"
    scene.write_text((SCENES / "robin_coefficient.toml").read_text())
    assert _library_run(tmp_path / "cache", str(scene), 0.25, False)["sympy"]
    assert not _library_run(tmp_path / "cache", str(scene), 0.25, False)["sympy"]
    scene.write_text(scene.read_text() + "\n# an edit: another file, another key\n")
    assert _library_run(tmp_path / "cache", str(scene), 0.25, False)["sympy"]


AT = (
    "import sys, json, dtmgen; "
    "r = dtmgen.solve(sys.argv[1], dtmgen.SolveOptions(method='dtm4', order=4, spacing=0.25, estimate=False)); "
    "at = r.at([[float(c) for c in sys.argv[2].split(',')]]); "
    "print(json.dumps({'sympy': 'sympy' in sys.modules, 'scene': type(r.scene).__name__, 'at': at}))"
)


def _at_run(cache, scene: str, point: str) -> dict:
    env = dict(os.environ, DTMGEN_CACHE=str(cache))
    out = subprocess.run([sys.executable, "-c", AT, scene, point], capture_output=True, text=True, env=env, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_values_at_points_of_a_cached_scene_need_sympy_only_for_derived_quantities(tmp_path):
    """``result.at`` on a compiled scene: the fields from the expansions without SymPy; the
    ``[derived]`` quantities (symbolic expressions) from the full scene, the same values."""
    first = _at_run(tmp_path / "cache", "poisson2d", "1,1")
    second = _at_run(tmp_path / "cache", "poisson2d", "1,1")
    assert second["scene"] == "CompiledScene" and not second["sympy"]
    assert second["at"] == first["at"]
    first = _at_run(tmp_path / "cache", "kirsch", "3,2")
    second = _at_run(tmp_path / "cache", "kirsch", "3,2")
    assert second["scene"] == "CompiledScene" and second["sympy"]
    assert list(second["at"][0]["values"]) == ["u", "v", "sxx", "syy", "sxy"]
    assert second["at"] == first["at"]
