"""The generated data functions (source transforms, boundary data) against SymPy, and the shared
subexpressions' printing: each column the same double as the column printed on its own."""

import numpy as np
import pytest
import sympy as sp

from dtmgen import generate
from dtmgen.codegen import load_module
from dtmgen.codegen.printer import expression
from dtmgen.codegen.shared import shared_columns
from dtmgen.scene.model import NORMALS
from dtmgen.transform.taylor import node_symbols

# scenes with sources and boundary data: trigonometric data (poisson2d at order 8), coordinate-
# dependent coefficients (diffusion2d), a curved part's data in the normal (block_cavity), 3D (poisson3d)
SCENES = [("poisson2d", "dtm", 8), ("diffusion2d", "dtm", 4), ("block_cavity", "dtm", 2), ("poisson3d", "dtm", 4)]


def _lambdified(exprs, arguments):
    function = sp.lambdify(arguments, list(exprs), modules="numpy")
    return lambda *values: np.stack(
        [np.broadcast_to(np.asarray(v, dtype=float), values[0].shape) for v in function(*values)], axis=-1
    )


@pytest.mark.parametrize("entry", SCENES, ids=lambda e: f"{e[0]}_{e[1]}_p{e[2]}")
def test_data_functions_equal_a_lambdify_of_the_same_expressions(entry, tmp_path):
    name, family, order = entry
    generated = generate(name, order, None, family)
    (tmp_path / generated.filename).write_text(generated.text)
    module = load_module(tmp_path / generated.filename)
    le = generated.expansion
    scene = le.transform.scene
    dim = scene.dimension
    to_coords = dict(zip(node_symbols(scene.coordinates), scene.coordinates, strict=True))
    rng = np.random.default_rng(3)
    points = rng.uniform(0.05, 0.95, size=(dim, 200))
    normals = rng.normal(size=(dim, 200))
    normals /= np.linalg.norm(normals, axis=0)
    checked = []
    if le.source_data:
        expected = _lambdified([sp.sympify(d).xreplace(to_coords) for d in le.source_data], scene.coordinates)
        checked.append((module.source_coefficients(*points), expected(*points)))
    for part, blocks in le.boundary.items():
        function = module.BOUNDARY_DATA[part]
        data = [sp.sympify(v).xreplace(to_coords) for b in blocks for v in b.data]
        if function is None:
            assert all(d == 0 for d in data), part
            continue
        curved = module.BOUNDARY_CURVED[part]
        arguments = (*points, *normals) if curved else tuple(points)
        symbols = (*scene.coordinates, *NORMALS[:dim]) if curved else scene.coordinates
        checked.append((function(*arguments), _lambdified(data, symbols)(*arguments)))
    assert len(checked) >= 2, "the scene should have sources and boundary data"
    for got, expected in checked:
        assert got.shape == expected.shape and got.dtype == np.float64
        scale = np.maximum(np.abs(expected), np.finfo(float).tiny)
        assert np.all(np.abs(got - expected) <= 1e-14 * scale)


def test_shared_columns_give_each_column_the_double_it_has_printed_alone():
    """Temporaries never regroup a product or a sum: ``(1/3)*sin(x)*cos(y)`` stays
    ``((1/3)*sin(x))*cos(y)`` and is not rounded as ``(1/3)*(sin(x)*cos(y))``."""
    x, y = sp.symbols("x y")
    s, c = sp.sin(x), sp.cos(y)
    exprs = [
        sp.Rational(1, 3) * s * c,
        sp.Rational(-1, 7) * s * c,
        s * c,
        s * c + sp.Rational(1, 3) * sp.exp(x * y),
        sp.sqrt(x + y) / 3 - 2 * s * c,
        5 * x / (x + y) + sp.exp(x * y) ** 2,
        sp.Integer(0) + 2,
    ]
    temporaries, columns = shared_columns(exprs)
    assert len(temporaries) >= 3, temporaries  # sin(x), cos(y), sin(x)*cos(y), exp(x*y) at least
    assert all("np.sin(x)" not in text for text in columns)  # computed once, in a temporary
    body = "".join(f"    {n} = {v}\n" for n, v in temporaries)
    shared = "def shared(x, y):\n" + body + "    return [" + ", ".join(columns) + "]\n"
    alone = "def alone(x, y):\n    return [" + ", ".join(expression(e) for e in exprs) + "]\n"
    namespace = {"np": np}
    exec(shared + alone, namespace)  # noqa: S102 (code printed above from SymPy expressions)
    rng = np.random.default_rng(5)
    xs, ys = rng.uniform(0.1, 3, size=(2, 10_000))
    for got, expected in zip(namespace["shared"](xs, ys), namespace["alone"](xs, ys), strict=True):
        assert np.array_equal(np.broadcast_to(got, xs.shape), np.broadcast_to(expected, xs.shape))


def test_a_temporary_used_once_is_printed_into_its_use():
    x, y = sp.symbols("x y")
    inner = sp.sin(x)
    temporaries, columns = shared_columns([inner * sp.cos(y), inner * sp.cos(y)])
    assert [v for _, v in temporaries] == ["np.sin(x)*np.cos(y)"] and columns == ["_t0", "_t0"]


@pytest.mark.parametrize("name", ["kirsch", "laplace2d_closed"])
def test_the_compiled_scene_s_exact_solution_shares_its_subexpressions_bit_for_bit(name):
    """Kirsch's displacements compute their angle and radius once; laplace2d_closed's series keeps
    its index inside the sum (a term of k is never hoisted out of it)."""
    from dtmgen import load_scene
    from dtmgen.codegen.scene_module import render_scene

    scene = load_scene(name)
    text = render_scene(scene)
    body = text[text.index("def exact(") : text.index("\n\n\n", text.index("def exact("))]
    namespace: dict = {}
    exec(compile(text, f"{name}_scene", "exec"), namespace)  # noqa: S102 (the rendered module)
    rng = np.random.default_rng(2)
    lows, highs = scene.domain.float_bounds
    points = (lows + (highs - lows) * rng.random((500, scene.dimension))).T
    got = namespace["exact"](*points)
    for f, value in zip(scene.fields, got, strict=True):
        expected = sp.lambdify(scene.coordinates, scene.substitute_parameters(scene.exact[f]), "numpy")(*points)
        assert np.array_equal(np.broadcast_to(value, expected.shape), expected)
    if name == "kirsch":
        assert body.count("arctan2") == 1 and body.count("_t0 = x**2 + y**2") == 1
    else:
        assert "for k in range" in body and not any("k" in line.split("=")[1] for line in body.splitlines()[2:-1])
