"""A cached solve reads its scene from the cache without SymPy (dtmgen/codegen/compiled_scene.py): the
compiled scene answers as the scene does, its data functions give lambdify's doubles, a warm
`dtmgen solve` in a fresh process imports no SymPy, and damaged, stale or foreign entries are not used."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib

import numpy as np
import pytest
import sympy as sp

from dtmgen import SolveOptions
from dtmgen.codegen import UnsafeCacheError
from dtmgen.codegen import compiled_scene as cs
from dtmgen.codegen.compiled_scene import CompiledScene, dirichlet_functions, exact_function, load_compiled
from dtmgen.codegen.hashing import scene_hash
from dtmgen.runtime import solve, uniform_grid
from dtmgen.runtime.result import exact_values
from dtmgen.scene import load_scene, shipped_scene_names
from dtmgen.scene.files import rebuildable, resolve_scene_path
from tests.conftest import SCENES

posix = pytest.mark.skipif(os.name != "posix", reason="POSIX links")


def _qualifies(name: str) -> bool:
    """A steady scene, no eigenproblem, a domain rebuilt from its table without SymPy."""
    from dtmgen.scene.model import Scene

    scene = load_scene(name)
    table = tomllib.loads(resolve_scene_path(name).read_text())
    return type(scene) is Scene and scene.eigenvalue is None and rebuildable(table["domain"])


QUALIFYING = [name for name in shipped_scene_names() if _qualifies(name)]


def _compiled(name: str, monkeypatch) -> CompiledScene:
    monkeypatch.setattr(cs, "_COMPILED", {})
    assert not isinstance(load_compiled(name), CompiledScene)  # the first load parses it and writes the entries
    monkeypatch.setattr(cs, "_COMPILED", {})
    compiled = load_compiled(name)
    assert isinstance(compiled, CompiledScene), name
    return compiled


def test_the_shipped_scenes_that_qualify(monkeypatch):
    assert {"poisson2d", "laplace2d", "plate", "kirsch", "poisson3d", "lshape", "beam"} <= set(QUALIFYING)
    assert "ellipse_robin" not in QUALIFYING and "bracket" not in QUALIFYING  # an implicit domain, a mesh


@pytest.mark.parametrize("name", QUALIFYING)
def test_a_compiled_scene_answers_as_the_scene_does(name, fresh_cache, monkeypatch):
    scene = load_scene(name)
    compiled = _compiled(name, monkeypatch)
    assert compiled.name == scene.name and compiled.origin == scene.origin and compiled.dimension == scene.dimension
    assert compiled.field_names == scene.field_names and compiled.field_orders == scene.field_orders
    assert compiled.conditions_needed == scene.conditions_needed and scene_hash(compiled) == scene_hash(scene)
    assert compiled.domain.describe() == scene.domain.describe() and compiled.domain.parts == scene.domain.parts
    np.testing.assert_array_equal(compiled.domain.float_bounds, scene.domain.float_bounds)
    for part in scene.domain.parts:
        assert [bc.index for bc in compiled.conditions_on(part)] == [
            scene.boundary.index(bc) for bc in scene.conditions_on(part)
        ]
    if scene.dimension == 2 or name == "poisson3d":
        spacing = min(float(b - a) for a, b in scene.domain.bounds) / 6
        ours, theirs = uniform_grid(compiled, spacing=spacing), uniform_grid(scene, spacing=spacing)
        np.testing.assert_array_equal(ours.points, theirs.points)
        np.testing.assert_array_equal(ours.part, theirs.part)
        np.testing.assert_array_equal(ours.normals, theirs.normals)


@pytest.mark.parametrize("name", QUALIFYING)
def test_the_data_functions_give_lambdify_s_doubles(name):
    scene = load_scene(name)
    rng = np.random.default_rng(1)
    lows, highs = scene.domain.float_bounds
    points = lows + (highs - lows) * rng.random((200, scene.dimension))
    if scene.exact:
        expected = np.stack(
            [
                np.broadcast_to(
                    sp.lambdify(scene.coordinates, scene.substitute_parameters(scene.exact[f]), "numpy")(*points.T),
                    (len(points),),
                )
                for f in scene.fields
            ],
            axis=-1,
        )
        np.testing.assert_array_equal(exact_values(scene, points), expected)  # bit for bit
    else:
        assert exact_function(scene) is None and exact_values(scene, points) is None
    for part in scene.domain.parts:
        values = [
            (scene.fields.index(bc.equations[0].lhs), scene.substitute_parameters(bc.equations[0].rhs))
            for bc in scene.conditions_on(part)
            if bc.kind == "dirichlet"
        ]
        functions = dirichlet_functions(scene, part)
        assert [f for f, _ in functions] == [f for f, _ in values]
        for (_, function), (_, value) in zip(functions, values, strict=True):
            with np.errstate(all="ignore"):
                expected = np.broadcast_to(sp.lambdify(scene.coordinates, value, "numpy")(*points.T), (len(points),))
            np.testing.assert_array_equal(cs.evaluate(function, points), expected)


def test_a_solve_of_the_compiled_scene_is_the_solve_of_the_scene(fresh_cache, monkeypatch):
    compiled = _compiled("poisson2d", monkeypatch)
    options = SolveOptions(method="dtm4", order=6, spacing=0.5)
    ours, theirs = solve(compiled, options), solve(load_scene("poisson2d"), options)
    np.testing.assert_array_equal(ours.values, theirs.values)
    np.testing.assert_array_equal(ours.coefficients, theirs.coefficients)
    assert ours.l2_error_percent == theirs.l2_error_percent and ours.scene is compiled


def _warm_run(cache, *args: str) -> dict:
    code = (
        "import sys, json; from dtmgen.cli import main; code = main(sys.argv[1:]); "
        "print(json.dumps({'code': code, 'sympy': 'sympy' in sys.modules, 'jinja2': 'jinja2' in sys.modules}))"
    )
    env = dict(os.environ, DTMGEN_CACHE=str(cache))
    out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, env=env, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_a_warm_solve_in_a_fresh_process_imports_no_sympy(tmp_path):
    args = (
        "solve",
        "poisson2d",
        "--method",
        "dtm4",
        "--order",
        "4",
        "--spacing",
        "0.5",
        "--json",
        str(tmp_path / "r.json"),
    )
    first = _warm_run(tmp_path / "cache", *args)
    assert first == {"code": 0, "sympy": True, "jinja2": True}  # generating needs both
    cold = json.loads((tmp_path / "r.json").read_text())
    second = _warm_run(tmp_path / "cache", *args)
    assert second == {"code": 0, "sympy": False, "jinja2": False}
    warm = json.loads((tmp_path / "r.json").read_text())
    for key in ("l2_error_percent", "estimated_error_percent", "residual", "max_local_condition", "warnings"):
        assert warm[key] == cold[key], key


@pytest.mark.slow
def test_a_warm_solve_of_a_scene_file_of_the_user_imports_no_sympy(tmp_path):
    scene = tmp_path / "mine.toml"
    scene.write_text((SCENES / "robin_coefficient.toml").read_text())
    args = ("solve", str(scene), "--method", "dtm4", "--order", "4", "--spacing", "0.25", "--no-estimate")
    assert _warm_run(tmp_path / "cache", *args)["sympy"]
    assert not _warm_run(tmp_path / "cache", *args)["sympy"]
    scene.write_text(scene.read_text() + "\n# an edit: another file, another key\n")
    assert _warm_run(tmp_path / "cache", *args)["sympy"]


def test_an_edited_scene_file_is_solved_as_it_now_reads(tmp_path, fresh_cache, monkeypatch):
    scene = tmp_path / "square.toml"
    text = (
        'name = "square"\ncoordinates = ["x", "y"]\nfields = ["u"]\nequations = ["diff(u, x, 2) + diff(u, y, 2) = 0"]\n'
        '[domain]\nkind = "box"\nbounds = [[0, 1], [0, 1]]\n[[boundary]]\nwhere = "all"\nkind = "dirichlet"\n'
        'field = "u"\nvalue = "VALUE"\n[exact]\nu = "VALUE"\n'
    )
    scene.write_text(text.replace("VALUE", "1 + x"))
    for _ in range(2):
        monkeypatch.setattr(cs, "_COMPILED", {})
        first = load_compiled(scene)
    assert isinstance(first, CompiledScene) and exact_values(first, np.array([[0.5, 0.5]])).tolist() == [[1.5]]
    scene.write_text(text.replace("VALUE", "2 + y"))
    monkeypatch.setattr(cs, "_COMPILED", {})
    again = load_compiled(scene)
    assert not isinstance(again, CompiledScene) and exact_values(again, np.array([[0.5, 0.5]])).tolist() == [[2.5]]


@pytest.mark.parametrize("damage", ["link", "module"])
def test_a_damaged_entry_is_not_used_and_is_written_again(fresh_cache, monkeypatch, damage):
    _compiled("poisson2d", monkeypatch)
    (link,) = fresh_cache.glob("scene_file_*.link")
    module = fresh_cache / link.read_text().split("\n")[0]
    target = link if damage == "link" else module
    good = target.read_text()
    target.write_text(good[: len(good) // 2])  # a killed writer
    monkeypatch.setattr(cs, "_COMPILED", {})
    assert not isinstance(load_compiled("poisson2d"), CompiledScene)
    assert target.read_text() == good
    monkeypatch.setattr(cs, "_COMPILED", {})
    assert isinstance(load_compiled("poisson2d"), CompiledScene)


@posix
def test_a_linked_entry_is_refused_not_followed(tmp_path, fresh_cache, monkeypatch):
    _compiled("poisson2d", monkeypatch)
    (link,) = fresh_cache.glob("scene_file_*.link")
    elsewhere = tmp_path / "elsewhere.link"
    elsewhere.write_text(link.read_text())
    link.unlink()
    link.symlink_to(elsewhere)
    monkeypatch.setattr(cs, "_COMPILED", {})
    with pytest.raises(UnsafeCacheError, match="is a symbolic link"):
        load_compiled("poisson2d")


@pytest.mark.parametrize("name", ["heat2d", "ellipse_robin", "membrane_square"])
def test_scenes_that_need_sympy_to_rebuild_get_no_link(name, fresh_cache, monkeypatch):
    """A transient scene, an implicit domain, an eigenproblem: loaded as they are, every time."""
    for _ in range(2):
        monkeypatch.setattr(cs, "_COMPILED", {})
        assert not isinstance(load_compiled(name), CompiledScene)
    assert not list(fresh_cache.glob("scene_file_*.link"))


def test_symbolic_attributes_come_from_the_full_scene(fresh_cache, monkeypatch):
    compiled = _compiled("poisson2d", monkeypatch)
    scene = load_scene("poisson2d")
    assert compiled.equations == scene.equations and compiled.fields == scene.fields
    assert compiled.conditions_on("left")[0].equations == scene.conditions_on("left")[0].equations
