"""Scenes: both front doors, override order, and refusal of hostile or malformed input."""

import pytest
import sympy as sp

from dtmgen import Box, Scene, SceneError, dirichlet, load_scene, local_expansion
from dtmgen.cli import main
from dtmgen.codegen.hashing import scene_hash
from dtmgen.scene import boundary_equations, scene_from_toml

ISSUE_EXAMPLE = """
name = "poisson2d"                      # [a-z][a-z0-9_]*
coordinates = ["x", "y"]
fields = ["T"]
parameters = {}                          # name = number, usable in every expression
equations = ["diff(T, x, 2) + diff(T, y, 2) = -2*sin(x)*cos(y)"]
[domain]
kind = "box"
bounds = [[0, 4], [0, 9]]
[[boundary]]                             # parts of a box: all, left, right, bottom, top, front, back
where = "all"
kind = "dirichlet"
field = "T"
value = "sin(x)*cos(y)"
[[boundary]]                             # general linear boundary equations (Neumann, Robin,
where = "right"                          # traction); nx, ny, nz are the outward normal
kind = "equation"
equations = ["nx*diff(T, x) + ny*diff(T, y) = cos(4)*cos(y)"]
[exact]
T = "sin(x)*cos(y)"
"""


def test_issue_example_is_accepted_and_right_overrides_all():
    scene = scene_from_toml(ISSUE_EXAMPLE)
    assert [bc.kind for bc in scene.conditions_on("right")] == ["equation"]
    assert [bc.kind for bc in scene.conditions_on("left")] == ["dirichlet"]


def test_python_and_toml_front_doors_build_the_same_scene():
    x, y = sp.symbols("x y")
    T = sp.Function("T")
    scene = Scene(
        name="poisson2d",
        coordinates=(x, y),
        fields=(T,),
        equations=[sp.Eq(sp.Derivative(T(x, y), (x, 2)) + sp.Derivative(T(x, y), (y, 2)), -2 * sp.sin(x) * sp.cos(y))],
        domain=Box([[0, 4], [0, 9]]),
        boundary=[dirichlet("all", T(x, y), sp.sin(x) * sp.cos(y))],
        exact={T: sp.sin(x) * sp.cos(y)},
    )
    assert scene_hash(scene) == scene_hash(load_scene("poisson2d"))


def test_later_entries_override_earlier_ones_on_shared_parts():
    scene = load_scene("laplace2d")
    # top then left/right/bottom: the corners (on left/right too) take the later T = 0
    assert scene.conditions_on("left")[0].equations[0].rhs == 0
    assert scene.conditions_on("top")[0].equations[0].rhs == 100


def _toml(**overrides):
    bc = overrides.pop("_bc", '[[boundary]]\nwhere = "all"\nkind = "dirichlet"\nfield = "T"\nvalue = "0"\n')
    base = {
        "name": '"demo"',
        "coordinates": '["x", "y"]',
        "fields": '["T"]',
        "equations": '["diff(T, x, 2) + diff(T, y, 2) = 0"]',
    }
    base.update(overrides)
    head = "\n".join(f"{k} = {v}" for k, v in base.items())
    return head + '\n[domain]\nkind = "box"\nbounds = [[0, 1], [0, 1]]\n' + bc


HOSTILE = {
    "import": ("[\"__import__('os').system('touch pwned') = 0\"]", "__import__"),
    "attribute": ('["x.__class__ + diff(T, x, 2) = 0"]', "attribute access"),
    "unknown name": ('["diff(T, x, 2) + q = 0"]', "unknown name 'q'"),
    "unknown function": ('["eval(T) = 0"]', "function 'eval' is not allowed"),
    "lambda": ('["(lambda: 1)() + T = 0"]', "lambda"),
    "subscript": ('["T[0] = 0"]', "subscripting"),
    "string": ("[\"'a' + T = 0\"]", "not a number"),
    "huge power": ('["T + 2**10**10 = 0"]', "exponent"),
    "two equals": ('["T = 0 = 1"]', "exactly one '='"),
    "comparison": ('["T == 0"]', "exactly one '='"),
    "dunder name": ('["__builtins__ + T = 0"]', "may not start with '_'"),
    "starred arg": ('["sin(*[x]) + T = 0"]', "starred arguments"),
}


@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_hostile_expressions_are_refused_and_nothing_is_written(case, tmp_path, capsys, monkeypatch):
    equations, message = HOSTILE[case]
    path = tmp_path / "scene.toml"
    path.write_text(_toml(equations=equations))
    out = tmp_path / "out"
    monkeypatch.chdir(tmp_path)
    assert main(["generate", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and "equations[0]" in err and "scene.toml" in err
    assert not out.exists() and not (tmp_path / "pwned").exists()


MALFORMED = {
    "bad name": (_toml(name='"Bad-Name"'), "scene name must match"),
    "reserved field": (_toml(fields='["sin"]', equations='["diff(sin, x, 2) = 0"]'), "reserved"),
    "duplicate name": (_toml(fields='["x"]'), "declared twice"),
    "count mismatch": (_toml(fields='["T", "S"]'), "1 equation(s) for 2 field(s)"),
    "missing bc": (
        _toml(_bc='[[boundary]]\nwhere = "left"\nkind = "dirichlet"\nfield = "T"\nvalue = "0"\n'),
        "no boundary condition on part 'right'",
    ),
    "unknown part": (
        _toml(_bc='[[boundary]]\nwhere = "north"\nkind = "dirichlet"\nfield = "T"\nvalue = "0"\n'),
        "unknown boundary part 'north'",
    ),
    "unknown kind": (
        _toml(_bc='[[boundary]]\nwhere = "all"\nkind = "magic"\nfield = "T"\nvalue = "0"\n'),
        "unknown boundary kind",
    ),
    "normal in pde": (_toml(equations='["diff(T, x, 2) + nx = 0"]'), "unknown name 'nx'"),
    "bad toml": ("name = ", "not valid TOML"),
    "unknown key": (_toml(colour='"red"'), "unknown top-level keys"),
    "dirichlet values": (
        _toml(_bc='[[boundary]]\nwhere = "all"\nkind = "dirichlet"\nvalues = { T = "0" }\n'),
        "unknown keys ['values'] for a dirichlet entry; it takes where, kind, field, value, label",
    ),
    "equation value": (
        _toml(_bc='[[boundary]]\nwhere = "all"\nkind = "equation"\nvalue = "0"\n'),
        "unknown keys ['value'] for an equation entry; it takes where, kind, equations, label",
    ),
    "no field": (_toml(equations='["x = 0"]'), "contains no field"),
    "bad bounds": (_toml().replace("[[0, 1], [0, 1]]", "[[1, 0], [0, 1]]"), "low must be below high"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_scenes_are_refused_with_a_clear_message(case, tmp_path, capsys):
    text, message = MALFORMED[case]
    path = tmp_path / "scene.toml"
    path.write_text(text)
    out = tmp_path / "out"
    assert main(["generate", str(path), "--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_pde_of_higher_order_than_the_expansion_is_refused(tmp_path, capsys):
    path = tmp_path / "scene.toml"
    path.write_text(_toml())
    assert main(["generate", str(path), "--order", "1", "--out", str(tmp_path / "out")]) == 2
    assert "derivatives of order 2" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_too_many_terms_is_refused():
    with pytest.raises(SceneError, match="terms must be between 1 and 7"):
        local_expansion("laplace2d", order=3, terms=8)


def test_python_front_door_validates_too():
    x = sp.Symbol("x")
    u = sp.Function("u")
    with pytest.raises(SceneError, match="no boundary condition on part 'right'"):
        Scene(
            name="s",
            coordinates=(x,),
            fields=(u,),
            equations=[sp.Eq(u(x).diff(x, 2), 0)],
            domain=Box([[0, 1]]),
            boundary=[dirichlet("left", u(x), 0)],
        )
    with pytest.raises(SceneError, match="sympy Function"):
        Scene(name="s", coordinates=(x,), fields=(3,), equations=[], domain=Box([[0, 1]]), boundary=[])
    with pytest.raises(SceneError, match="no DTM rule for this function of a field"):
        local_expansion(
            Scene(
                name="s",
                coordinates=(x,),
                fields=(u,),
                equations=[sp.Eq(sp.Abs(u(x)), 0)],
                domain=Box([[0, 1]]),
                boundary=[dirichlet("all", u(x), 0)],
            ),
            order=2,
        )


def test_robin_condition_is_an_equation_boundary():
    x = sp.Symbol("x")
    u = sp.Function("u")(x)
    nx = sp.Symbol("nx")
    scene = Scene(
        name="robin",
        coordinates=(x,),
        fields=(u,),
        equations=[sp.Eq(u.diff(x, 2), 1)],
        domain=Box([[0, 1]]),
        boundary=[dirichlet("left", u, 0), boundary_equations("right", [sp.Eq(nx * u.diff(x) + 2 * u, 3)])],
    )
    le = local_expansion(scene, order=3)
    (block,) = le.boundary["right"]
    assert list(block.rows[0, :4]) == [2, 1, 0, 0] and block.data[0] == 3


def test_keyword_arguments_are_refused_in_values():
    from dtmgen.scene import Namespace, parse_expression

    x = sp.Symbol("x")
    with pytest.raises(SceneError, match="keyword arguments"):
        parse_expression("sin(x=1)", Namespace(symbols={"x": x}, coordinates=(x,)), where="demo.toml: exact.T")


def test_loading_an_unchanged_scene_file_again_gives_the_same_scene(tmp_path):
    from importlib import resources

    text = resources.files("dtmgen.scenes").joinpath("poisson2d.toml").read_text()
    path = tmp_path / "mine.toml"
    path.write_text(text)
    first = load_scene(path)
    assert load_scene(path) is first  # parsed once per process while the text is unchanged
    path.write_text(text.replace('name = "poisson2d"', 'name = "mine"'))
    edited = load_scene(path)
    assert edited is not first and edited.name == "mine" and first.name == "poisson2d"
    assert scene_hash(edited) != scene_hash(first)
