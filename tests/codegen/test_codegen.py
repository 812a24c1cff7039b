"""Generated modules: byte-identical regeneration, contents, numerics, cache behaviour."""

import ast
import shutil
import subprocess
import sys

import numpy as np
import pytest
import sympy as sp

from dtmgen import cached_module, generate, load_scene
from dtmgen.codegen import DamagedModuleError, load_module
from dtmgen.runtime.basis import reduced_basis
from dtmgen.shipped import SHIPPED_MODULES
from dtmgen.transform import taylor_coefficient
from tests.conftest import ROOT

GENERATED = ROOT / "generated"


@pytest.mark.parametrize("entry", SHIPPED_MODULES, ids=lambda e: "_".join(map(str, e)))
def test_regeneration_is_byte_identical(entry):
    name, family, order, terms = entry
    generated = generate(name, order, terms, family)
    committed = (GENERATED / generated.filename).read_bytes()
    stale = f"generated/{generated.filename} is stale: run dtmgen generate --shipped --out generated"
    assert generated.text.encode() == committed, stale


def test_generated_folder_holds_exactly_the_shipped_modules():
    expected = {generate(n, o, t, f).filename for n, f, o, t in SHIPPED_MODULES}
    assert {p.name for p in GENERATED.glob("*.py")} == expected


def test_generated_modules_are_ruff_clean():
    ruff = shutil.which("ruff") or str(ROOT / ".venv" / "bin" / "ruff")
    result = subprocess.run([ruff, "check", str(GENERATED)], capture_output=True, text=True, cwd=ROOT)
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.mark.parametrize("path", sorted(GENERATED.glob("*.py")), ids=lambda p: p.name)
def test_generated_modules_import_only_numpy(path):
    tree = ast.parse(path.read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add(node.module)
    assert imported <= {"numpy", "math"}


def test_header_names_scene_hash_version_and_generator_fingerprint():
    module = load_module(GENERATED / "poisson2d_dtm_p8.py")
    header = (GENERATED / "poisson2d_dtm_p8.py").read_text().split('"""')[1]
    assert module.SCENE_HASH in header
    assert "dtmgen 0.1.0" in header
    assert f"generator fingerprint: {module.GENERATOR_FINGERPRINT}" in header
    assert (module.ORDER, module.TERMS, module.FAMILY) == (8, None, "dtm")


def test_every_shipped_module_carries_the_fingerprint_of_the_generator_that_the_cache_key_holds():
    """A change to the scene, transform, expansion or codegen stages changes the fingerprint: the
    shipped modules are then stale until generated/ is regenerated."""
    from dtmgen.codegen.hashing import generator_fingerprint

    current = generator_fingerprint()
    stale = [p.name for p in sorted(GENERATED.glob("*.py")) if load_module(p).GENERATOR_FINGERPRINT != current]
    assert not stale, f"{stale} were made by another generator: run dtmgen generate --shipped --out generated"


def test_module_holds_only_what_the_scene_uses():
    laplace = (GENERATED / "laplace2d_dtm_p3_n6.py").read_text()
    assert "def source_coefficients" not in laplace and "KNOWN" not in laplace  # homogeneous
    bvp = (GENERATED / "bvp1d_dtm_p5.py").read_text()
    assert "dy" not in bvp and '"y"' not in bvp  # 1D: no y
    ssph = (GENERATED / "poisson2d_ssph_p2.py").read_text()
    assert "REDUCTION" not in ssph and "FREE" not in ssph  # full basis only
    plate = load_module(GENERATED / "plate_dtm_p2.py")
    assert plate.BOUNDARY_DATA["top"] is None and plate.BOUNDARY_DATA["right"] is not None


#: The functions a generated module may define: its scene's relations, sources and boundary
#: conditions. The algorithms that are the same for every scene (the monomials, the elimination of
#: node-dependent relations, the reduced basis) live once in the runtime.
SCENE_FUNCTIONS = {
    "constraint_rows", "eigen_constraint_rows", "source_coefficients",
    "relation_residuals", "relation_jacobian", "relation_parameter_derivative",
}  # fmt: skip


@pytest.mark.parametrize("path", sorted(GENERATED.glob("*.py")), ids=lambda p: p.name)
def test_generated_modules_define_only_their_scene_s_functions(path):
    tree = ast.parse(path.read_text())
    defined = {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}
    boundary = {name for name in defined if name.startswith(("boundary_rows_", "boundary_data_"))}
    assert defined - boundary <= SCENE_FUNCTIONS, path.name
    assert not [node for node in tree.body if isinstance(node, ast.ClassDef)]


def _names(text: str) -> set[str]:
    """Every name a module's code binds or reads, less those of the scene (coordinates, normals,
    parameters kept symbolic) and the ``_``-prefixed locals no user name can be."""
    tree = ast.parse(text)
    names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    names |= {n.arg for n in ast.walk(tree) if isinstance(n, ast.arg)}
    names |= {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
    return {n for n in names if not n.startswith("_")}


def test_every_name_of_a_generated_module_is_one_a_scene_may_not_use():
    from dtmgen.scene.expressions import GENERATED_NAMES, GENERATED_PREFIXES, RESERVED

    kept = generate("bratu1d", 4, None, "dtm", keep=("lam",)).text  # a parameter kept as an argument
    for name, text in [(p.name, p.read_text()) for p in sorted(GENERATED.glob("*.py"))] + [("bratu1d kept", kept)]:
        scene_names = {"x", "y", "z", "nx", "ny", "nz", "lam"}
        free = _names(text) - scene_names - RESERVED - GENERATED_NAMES
        free = {n for n in free if not n.startswith(GENERATED_PREFIXES)}
        assert not free, f"{name}: a user may name a coordinate or parameter {sorted(free)}"


def test_a_kept_parameter_may_share_a_name_with_a_local_of_the_relations(tmp_path):
    """The nonlinear relations' locals begin with _: a parameter ``c`` or ``out`` is not shadowed."""
    from dtmgen.scene import scene_from_toml

    text = (ROOT / "dtmgen" / "scenes" / "bratu1d.toml").read_text()
    coefficients = np.linspace(0.1, 0.5, 5)
    residuals = {}
    for name in ("lam", "c", "out"):
        module = generate(scene_from_toml(text.replace("lam", name)), 4, None, "dtm", keep=(name,))
        (tmp_path / f"{name}.py").write_text(module.text)
        m = load_module(tmp_path / f"{name}.py")
        residuals[name] = m.relation_residuals(np.array([0.3, 0.6]), coefficients, 1.0)
    assert np.array_equal(residuals["c"], residuals["lam"]) and np.array_equal(residuals["out"], residuals["lam"])


def test_reduced_basis_matches_eq_5_12_numerically():
    m = load_module(GENERATED / "laplace2d_dtm_p3_n6.py")
    dx, dy = np.random.default_rng(1).normal(size=(2, 7))
    offsets = np.stack([dx, dy], -1)
    expected = np.stack([np.ones(7), dx, dy, dx**2 - dy**2, dx * dy, dx**3 - 3 * dx * dy**2], -1)
    assert np.allclose(reduced_basis(m, offsets)[:, 0, :], expected)
    assert np.array_equal(reduced_basis(m, offsets, (0, 0)), reduced_basis(m, offsets))
    # d/dx of the basis against the exact derivative
    d_expected = np.stack([0 * dx, np.ones(7), 0 * dx, 2 * dx, dy, 3 * dx**2 - 3 * dy**2], -1)
    assert np.allclose(reduced_basis(m, offsets, (1, 0))[:, 0, :], d_expected)


def test_a_node_dependent_reduced_basis_satisfies_the_pde_at_its_node():
    """diffusion2d: div(k grad u) with k = 1 + x^2 + sin(pi y)/2; every basis function of a node
    has a zero homogeneous operator at the node (the relation at index 0)."""
    m = load_module(GENERATED / "diffusion2d_dtm_p4.py")
    x, y = 0.3, 0.7
    k, kx, ky = 1 + x**2 + np.sin(np.pi * y) / 2, 2 * x, np.pi * np.cos(np.pi * y) / 2
    zero = np.zeros(2)
    part = {d: reduced_basis(m, zero, d, node=(x, y))[0] for d in [(2, 0), (0, 2), (1, 0), (0, 1)]}
    operator = k * (part[2, 0] + part[0, 2]) + kx * part[1, 0] + ky * part[0, 1]
    assert np.abs(operator).max() < 1e-13 and np.abs(part[2, 0]).max() > 0.1
    with pytest.raises(ValueError, match="depends on the node"):
        reduced_basis(m, zero)
    with pytest.raises(ValueError, match="full Taylor basis"):
        reduced_basis(load_module(GENERATED / "poisson2d_ssph_p2.py"), zero)


def test_exact_taylor_coefficients_are_reproduced_by_the_reduced_expansion():
    """c = R a + K s holds for the exact solution's coefficients about a node (order 8)."""
    m = load_module(GENERATED / "poisson2d_dtm_p8.py")
    scene = load_scene("poisson2d")
    x, y = scene.coordinates
    node = (sp.Rational(13, 10), sp.Rational(-7, 10))
    exact = np.array([float(taylor_coefficient(sp.sin(x) * sp.cos(y), (x, y), tuple(e), node)) for e in m.EXPONENTS])
    free = np.array([exact[list(map(tuple, m.EXPONENTS)).index(e)] for _, e in m.FREE])
    sources = m.source_coefficients(float(node[0]), float(node[1]))
    rebuilt = m.REDUCTION @ free + m.KNOWN @ sources
    assert np.allclose(rebuilt, exact, atol=1e-14)
    assert np.allclose(m.CONSTRAINTS @ exact, m.CONSTRAINT_SOURCES @ sources, atol=1e-13)


def test_boundary_relations_hold_for_the_exact_solution():
    m = load_module(GENERATED / "plate_ssph_p2.py")
    scene = load_scene("plate")
    x, y = scene.coordinates
    params = dict(scene.parameters)
    exact = [scene.exact[f].xreplace(params) for f in scene.fields]
    for part, point in {"right": (1, sp.Rational(1, 20)), "top": (sp.Rational(3, 10), sp.Rational(1, 5))}.items():
        coeffs = np.array([float(taylor_coefficient(u, (x, y), tuple(e), point)) for u in exact for e in m.EXPONENTS])
        data = m.BOUNDARY_DATA[part]
        rhs = data(float(point[0]), float(point[1])) if data else np.zeros(len(m.BOUNDARY_INDEX[part]))
        scale = np.abs(m.BOUNDARY_ROWS[part]).max() * np.abs(coeffs).max()
        assert np.allclose(m.BOUNDARY_ROWS[part] @ coeffs, rhs, atol=1e-12 * scale), part


def test_cache_generates_once_and_regenerates_damaged_entries(tmp_path):
    first = cached_module("poisson2d", 2, cache_dir=tmp_path)
    files = list(tmp_path.glob("*.py"))
    assert len(files) == 1
    mtime = files[0].stat().st_mtime_ns
    again = cached_module("poisson2d", 2, cache_dir=tmp_path)
    assert again.SCENE_HASH == first.SCENE_HASH and files[0].stat().st_mtime_ns == mtime
    files[0].write_text(files[0].read_text()[:500])  # a killed writer, a truncated file
    with pytest.raises(DamagedModuleError):
        load_module(files[0])
    repaired = cached_module("poisson2d", 2, cache_dir=tmp_path)
    assert repaired.ORDER == 2 and load_module(files[0]).ORDER == 2
    cached_module("poisson2d", 3, cache_dir=tmp_path)
    assert len(list(tmp_path.glob("*.py"))) == 2  # a different option is a different key
    assert not list(tmp_path.glob(".*.tmp"))  # atomic writes leave no temporaries


@pytest.mark.slow
def test_generating_poisson2d_at_order_8_is_deterministic_across_processes(tmp_path):
    code = "from dtmgen import generate; import sys; sys.stdout.write(generate('poisson2d', 8).text)"
    outs = {
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
        for _ in range(2)
    }
    assert len(outs) == 1


@pytest.mark.slow
def test_concurrent_generators_leave_one_intact_module(tmp_path):
    code = (
        "import sys; from dtmgen import cached_module; "
        "m = cached_module('poisson2d', 4, cache_dir=sys.argv[1]); print(m.ORDER)"
    )
    procs = [
        subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], stdout=subprocess.PIPE, text=True)
        for _ in range(4)
    ]
    assert [p.communicate()[0].strip() for p in procs] == ["4"] * 4
    (path,) = tmp_path.glob("*.py")
    assert load_module(path).ORDER == 4 and not list(tmp_path.glob(".*.tmp"))


def test_cache_key_changes_with_the_generator_source(monkeypatch):
    from dtmgen.codegen import hashing

    scene = load_scene("poisson2d")
    before = hashing.request_key(scene, "dtm", 2, None, "t")
    monkeypatch.setattr(hashing, "generator_fingerprint", lambda: "another derivation")
    assert hashing.request_key(scene, "dtm", 2, None, "t") != before


def test_the_generator_fingerprint_covers_the_stages_sub_packages():
    from dtmgen.codegen.hashing import generator_sources

    names = {path.relative_to(ROOT / "dtmgen").as_posix() for path in generator_sources()}
    assert "transform/relations.py" in names and "codegen/render.py" in names
    assert any(name.startswith("scene/domains/") for name in names)  # a domain's meaning shapes the module
