"""Eigen solves: the pencils against the runtime's fits, against exact eigenvalues with observed
rates, the estimate, multiplicities, the spurious-mode rule, and every kind of scene."""

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.optimize as so
import scipy.special as ss

import dtmgen
from dtmgen import EigenOptions, SolveOptions, load_scene
from dtmgen.drivers.eigen import SourcePencil
from dtmgen.drivers.eigen.arnoldi import nearest
from dtmgen.runtime.assembly import assemble
from dtmgen.runtime.elimination import eliminate
from dtmgen.runtime.local import FitSettings, ScaledBasis, local_fits
from dtmgen.runtime.solver import _coefficients, equilibrate_rows, fitted, prepare

STRING = """
name = "{name}"
coordinates = ["x"]
fields = ["u"]
eigenvalue = "lam"
equations = ["{equation}"]
[domain]
kind = "box"
bounds = [[0, 1]]
[[boundary]]
where = "all"
kind = "dirichlet"
field = "u"
value = "0"
"""

PLANE_STRESS = """
# in-plane vibration of a square (Y = rho = 1, nu = 0.3) whose edges slide: the normal displacement
# and the shear traction vanish. Its modes separate: dilatational ones at lam = pi^2 (m^2 + n^2) Y/(1 - nu^2)
# (m, n >= 0, not both 0) and shear ones at lam = pi^2 (m^2 + n^2) Y/(2 (1 + nu)) (m, n >= 1).
name = "plane_modes"
coordinates = ["x", "y"]
fields = ["u", "v"]
parameters = { Y = 1, nu = 0.3 }
eigenvalue = "lam"
equations = [
  "Y/(1 - nu^2)*(diff(u, x, 2) + (1 - nu)/2*diff(u, y, 2) + (1 + nu)/2*diff(v, x, y)) + lam*u = 0",
  "Y/(1 - nu^2)*(diff(v, y, 2) + (1 - nu)/2*diff(v, x, 2) + (1 + nu)/2*diff(u, x, y)) + lam*v = 0",
]
[domain]
kind = "box"
bounds = [[0, 1], [0, 1]]
[[boundary]]
where = ["left", "right"]
kind = "dirichlet"
field = "u"
value = "0"
[[boundary]]
where = ["left", "right"]
kind = "equation"
equations = ["diff(v, x) = 0"]
[[boundary]]
where = ["bottom", "top"]
kind = "dirichlet"
field = "v"
value = "0"
[[boundary]]
where = ["bottom", "top"]
kind = "equation"
equations = ["diff(u, y) = 0"]
"""


def scene_file(tmp_path, text, **fields):
    path = tmp_path / f"{fields.get('name', 'scene')}.toml"
    path.write_text(text.format(**fields) if fields else text)
    return load_scene(path)


def square(k):
    return np.sort([np.pi**2 * (m * m + n * n) for m in range(1, 8) for n in range(1, 8)])[:k]


def relative(result, exact):
    values = np.asarray(result.eigenvalues[: len(exact)]).real
    return np.abs(values / exact - 1)


# -- the source pencil is the runtime's fit with the eigenvalue's terms as sources --------------
def _sources_check(setup, method):
    setup, basis, fits, _ = fitted(setup)
    pencil = SourcePencil(setup, basis, fits)
    module, nodes = setup.module, setup.nodes
    rng = np.random.default_rng(1)
    T = rng.standard_normal(nodes.count)
    s = rng.standard_normal((len(pencil.required), pencil.n_r))
    from_pencil = pencil.coefficients(T) + np.einsum("nck,nk->nc", pencil.Q, s)
    physical = np.zeros((nodes.count, pencil.n_r))
    physical[pencil.required] = s / pencil.source_scale
    F, ne = len(module.FIELDS), len(module.EXPONENTS)
    if basis.per_node:  # the known part K_i s_i per node, from the relations solved at each node
        rows = module.constraint_rows(*setup.at.T)[..., module.PIVOT_ROWS, :]
        identity = np.broadcast_to(np.eye(pencil.n_r), (nodes.count, pencil.n_r, pencil.n_r))
        _, known, _ = eliminate(module, rows, identity)
        node_known = np.einsum("nck,nk->nc", known, physical) / basis.unscale
        with_sources = replace(basis, node_known=node_known.reshape(nodes.count, F, ne))
    else:
        known = np.asarray(module.EIGEN_KNOWN, dtype=float) / basis.unscale[:, None]
        with_sources = replace(basis, known=known.reshape(F, ne, -1))
    problem = setup.fit_problem(with_sources, module=module, sources=physical, lattice=None)
    fits_s = local_fits(problem, FitSettings(method))
    runtime = _coefficients(with_sources, fits_s, T[:, None], physical)[pencil.required]
    return from_pencil, runtime


@pytest.mark.parametrize("method", ["dtm3", "dtm4"])
def test_the_source_pencil_fits_as_the_runtime_does_with_sources(method):
    setup = prepare("membrane_square", SolveOptions(method=method, order=4, spacing=0.125))
    from_pencil, runtime = _sources_check(setup, method)
    assert np.allclose(from_pencil, runtime, rtol=1e-10, atol=1e-8 * np.abs(runtime).max())


def test_the_source_pencil_fits_node_dependent_relations_as_the_runtime_does(tmp_path):
    scene = scene_file(tmp_path, STRING, name="airy", equation="diff(u, x, 2) + lam*(1 + x)*u = 0")
    setup = prepare(scene, SolveOptions(method="dtm4", order=5, spacing=0.1))
    from_pencil, runtime = _sources_check(setup, "dtm4")
    assert np.allclose(from_pencil, runtime, rtol=1e-10, atol=1e-8 * np.abs(runtime).max())


class _ReducedAt(SimpleNamespace):
    """The module with the eigenvalue in the relations at ``lam`` (the basis reduced with it)."""

    @classmethod
    def of(cls, module, lam):
        A = np.asarray(module.CONSTRAINTS, dtype=float) + lam * np.asarray(module.EIGEN_CONSTRAINTS, dtype=float)
        exps = [tuple(e) for e in module.EXPONENTS.tolist()]
        dependent = [exps.index(tuple(e)) for _, e in module.DEPENDENT]
        free = [exps.index(tuple(e)) for _, e in module.FREE]
        R = np.zeros((A.shape[1], len(free)))
        R[free, np.arange(len(free))] = 1.0
        R[dependent] = -np.linalg.solve(A[:, dependent], A[:, free])
        attributes = {k: getattr(module, k) for k in dir(module) if not k.startswith("__")}
        return cls(**{**attributes, "REDUCTION": R})


def _smallest_singular_value(setup, lam):
    module = _ReducedAt.of(setup.module, lam)
    basis = ScaledBasis.from_module(module, setup.h)
    nodes = setup.nodes
    problem = setup.fit_problem(basis, module=module, sources=None, scale=None, lattice=None)
    fits = local_fits(problem, FitSettings(setup.options.method))
    matrix = assemble(module, basis, nodes, setup.neighbours, fits, None, setup.scene.conditions_needed).matrix
    singular = np.linalg.svd(equilibrate_rows(matrix)[0].toarray(), compute_uv=False)
    return singular[-1] / singular[0]


def test_dtm3_eigenvalues_are_those_of_dtm3_refitted_with_the_eigenvalue_in_the_basis():
    """The source form is DTM-III at every lam (its tests do not depend on the basis): its nodal
    matrix reduced with lam in the relations is singular at the pencil's eigenvalue."""
    options = SolveOptions(method="dtm3", order=4, spacing=0.125, estimate=False, eigen=EigenOptions(count=3))
    result = dtmgen.eigen("membrane_square", options)
    for lam in result.eigenvalues[:3]:
        assert _smallest_singular_value(result.setup, lam) < 1e-12
        assert _smallest_singular_value(result.setup, lam * (1 + 1e-5)) > 1e-8


def test_dtm4_eigenvalues_agree_with_dtm4_refitted_within_their_error():
    """DTM-IV's least-squares weights are those of the basis without lam: the refitted problem's
    eigenvalue (where its nodal matrix is singular) differs from the pencil's by a fraction of the
    error both make."""
    result = dtmgen.eigen(
        "membrane_square", SolveOptions(method="dtm4", order=4, spacing=0.125, eigen=EigenOptions(count=1))
    )
    lam = float(result.eigenvalues[0])
    refitted = so.minimize_scalar(
        lambda v: _smallest_singular_value(result.setup, v), bounds=(0.999 * lam, 1.001 * lam), method="bounded",
        options={"xatol": 1e-12 * lam},
    ).x  # fmt: skip
    exact = 2 * np.pi**2
    assert abs(refitted - lam) < 0.5 * abs(lam - exact)


def test_arnoldi_and_the_dense_pencil_agree():
    setup = prepare("membrane_square", SolveOptions(method="dtm4", order=4, spacing=0.125))
    setup, basis, fits, _ = fitted(setup)
    pencil = SourcePencil(setup, basis, fits)
    dense, _ = nearest(pencil, 0.0, 6, dense_limit=10**9)
    sparse, _ = nearest(pencil, 0.0, 6, dense_limit=0)
    assert np.allclose(np.sort(dense.real), np.sort(sparse.real), rtol=1e-11)


# -- accuracy, rates, estimates, multiplicities ------------------------------------------------
@pytest.mark.parametrize(
    "method, order, spacings, rate",
    [  # measured: 3.74, 3.97, 5.34 over one halving; ssph's error falls unevenly (4.0, 2.4, 3.5): 2.95 over two
        ("dtm4", 4, (0.1, 0.05), 3.3),
        ("dtm3", 4, (0.1, 0.05), 3.5),
        ("dtm4", 6, (0.1, 0.05), 5.0),
        ("ssph", 4, (0.1, 0.025), 2.7),
    ],
)
def test_square_membrane_converges_at_the_expansions_rate(method, order, spacings, rate):
    errors = []
    for spacing in spacings:
        result = dtmgen.eigen(
            "membrane_square", SolveOptions(method=method, order=order, spacing=spacing, estimate=False,
        eigen = EigenOptions(count=1)))  # fmt: skip
        errors.append(relative(result, square(1))[0])
    observed = np.log(errors[0] / errors[1]) / np.log(spacings[0] / spacings[1])
    assert observed > rate, (errors, observed)


def test_the_estimate_tracks_the_error_and_multiple_eigenvalues_are_grouped():
    result = dtmgen.eigen(
        "membrane_square", SolveOptions(method="dtm4", order=6, spacing=0.1, eigen=EigenOptions(count=6))
    )
    data = result.as_dict()
    errors = [m["relative_error"] for m in data["modes"]]
    estimates = [m["estimated_relative_error"] for m in data["modes"]]
    assert all(0.7 < e / t < 3 for e, t in zip(estimates, errors, strict=True)), (estimates, errors)
    assert [m["multiplicity"] for m in data["modes"]] == [1, 2, 2, 1, 2, 2]
    assert data["modes"][1]["group"] == data["modes"][2]["group"] != data["modes"][3]["group"]
    assert data["estimate"]["orders"] == [{"order": 7, "method": "dtm4"}, {"order": 8, "method": "dtm4"}]


@pytest.mark.slow
def test_the_disk_membrane_reaches_bessel_zeros_with_their_multiplicities():
    result = dtmgen.eigen(
        "membrane_disk", SolveOptions(method="dtm4", order=6, spacing=0.1, eigen=EigenOptions(count=6))
    )
    exact = [ss.jn_zeros(0, 1)[0] ** 2, *[ss.jn_zeros(1, 1)[0] ** 2] * 2, *[ss.jn_zeros(2, 1)[0] ** 2] * 2]
    assert np.all(relative(result, np.array(exact)) < 2e-5)
    assert [m["multiplicity"] for m in result.as_dict()["modes"]][:5] == [1, 2, 2, 2, 2]


def test_coordinate_dependent_coefficients(tmp_path):
    """(1 + x^2)(u'' + lam u) = 0 has the string's eigenvalues (n pi)^2 through node-dependent relations;
    u'' + lam (1 + x) u = 0 (Airy) has its eigenvalues where Ai and Bi combine to vanish at both ends."""
    scene = scene_file(tmp_path, STRING, name="string", equation="(1 + x^2)*(diff(u, x, 2) + lam*u) = 0")
    for method in ("dtm4", "dtm3", "ssph"):
        result = dtmgen.eigen(scene, SolveOptions(method=method, order=6, spacing=0.05, eigen=EigenOptions(count=3)))
        assert np.all(relative(result, np.pi**2 * np.array([1, 4, 9])) < 1e-4), method
    airy = scene_file(tmp_path, STRING, name="airy", equation="diff(u, x, 2) + lam*(1 + x)*u = 0")

    def ends(lam):  # u = Ai(z) Bi(z0) - Bi(z) Ai(z0), z = -lam^(1/3) (1 + x), vanishing at x = 0; at x = 1:
        a0, _, b0, _ = ss.airy(-np.cbrt(lam))
        a1, _, b1, _ = ss.airy(-np.cbrt(lam) * 2)
        return a1 * b0 - b1 * a0

    result = dtmgen.eigen(airy, SolveOptions(method="dtm4", order=6, spacing=0.05, eigen=EigenOptions(count=2)))
    for lam in result.eigenvalues:
        exact = so.brentq(ends, 0.98 * lam, 1.02 * lam, xtol=1e-14)
        assert abs(lam / exact - 1) < 1e-5


@pytest.mark.slow
def test_a_system_plane_stress_vibration(tmp_path):
    scene = scene_file(tmp_path, PLANE_STRESS)
    dilatation, shear = 1 / (1 - 0.09), 1 / 2.6
    exact = np.sort(
        [dilatation * np.pi**2 * (m * m + n * n) for m in range(4) for n in range(4) if m or n]
        + [shear * np.pi**2 * (m * m + n * n) for m in range(1, 4) for n in range(1, 4)]
    )[:6]
    result = dtmgen.eigen(scene, SolveOptions(method="dtm4", order=4, spacing=0.1, eigen=EigenOptions(count=6)))
    assert np.all(relative(result, exact) < 1e-2)
    assert [m["multiplicity"] for m in result.as_dict()["modes"]] == [1, 2, 2, 2, 2, 1]


@pytest.mark.slow
def test_fourth_order_beam_and_plate():
    beam = dtmgen.eigen("beam_modes", SolveOptions(method="dtm4", order=6, spacing=0.05, eigen=EigenOptions(count=3)))
    exact = np.array([12.36236336832619, 485.51881851337104, 3806.5462663914511])
    assert np.all(relative(beam, exact) < [2e-6, 1e-4, 1e-3])  # 1.2e-6, 4.8e-5, 3.8e-4
    for method in ("dtm4", "ssph"):
        plate = dtmgen.eigen(
            "plate_buckling",
            SolveOptions(method=method, order=6, spacing=0.1, estimate=False, eigen=EigenOptions(count=1)),
        )
        assert relative(plate, np.array([4 * np.pi**2]))[0] < 2e-3, method
    modes = dtmgen.eigen("plate_modes", SolveOptions(method="dtm4", order=6, spacing=0.1, eigen=EigenOptions(count=3)))
    assert np.all(relative(modes, np.pi**4 * np.array([4, 25, 25])) < 1e-2)


def test_a_free_beams_rigid_modes_are_a_double_eigenvalue_zero(tmp_path):
    path = tmp_path / "free.toml"
    text = STRING.format(name="free", equation="diff(u, x, 4) = lam*u")
    path.write_text(text.split("[[boundary]]")[0] + '[[boundary]]\nwhere = "all"\nkind = "equation"\n'
                    'equations = ["diff(u, x, 2) = 0", "diff(u, x, 3) = 0"]\n')  # fmt: skip
    result = dtmgen.eigen(
        load_scene(path), SolveOptions(method="dtm4", order=6, spacing=0.05, eigen=EigenOptions(count=3))
    )
    values = result.eigenvalues
    assert np.all(np.abs(values[:2]) < 1e-6) and abs(values[2] / 4.730040744862704**4 - 1) < 1e-4
    assert [m["multiplicity"] for m in result.as_dict()["modes"]][:2] == [2, 2]


def test_near_finds_the_eigenvalues_around_a_shift():
    result = dtmgen.eigen(
        "membrane_square", SolveOptions(method="dtm4", order=6, spacing=0.1, eigen=EigenOptions(count=2, near=130.0))
    )
    assert np.allclose(result.eigenvalues, 13 * np.pi**2, rtol=1e-3)


# -- spurious modes ----------------------------------------------------------------------------
@pytest.mark.slow
def test_spurious_modes_are_discarded_and_reported():
    """DTM-III at order 6 on the 11 x 11 grid has pairs on the nodes next to the boundary between
    5 pi^2 and 10 pi^2 that no higher order reproduces."""
    result = dtmgen.eigen(
        "membrane_square", SolveOptions(method="dtm3", order=6, spacing=0.1, eigen=EigenOptions(count=6))
    )
    assert np.all(relative(result, square(6)) < 2e-3)
    assert len(result.discarded) >= 4
    assert all("not reproduced at order 7" in m.reason for m in result.discarded)
    spurious = [m.value.real for m in result.discarded]
    unchecked = dtmgen.eigen(
        "membrane_square",
        SolveOptions(method="dtm3", order=6, spacing=0.1, estimate=False, eigen=EigenOptions(count=6)),
    )
    assert any(np.isclose(unchecked.eigenvalues, spurious[0], rtol=1e-9))
    assert not any(np.isclose(result.eigenvalues, spurious[0], rtol=1e-9))


def test_a_scene_with_complex_eigenvalues_reports_them_as_pairs(tmp_path):
    """u'' + lam v = 0, v'' - lam u = 0 gives u'''' = -lam^2 u: lam = +-i (n pi)^2."""
    text = (
        STRING.format(name="pairs", equation="diff(u, x, 2) + lam*v = 0")
        .replace('fields = ["u"]', 'fields = ["u", "v"]')
        .replace(
            'equations = ["diff(u, x, 2) + lam*v = 0"]',
            'equations = ["diff(u, x, 2) + lam*v = 0", "diff(v, x, 2) - lam*u = 0"]',
        )
    )
    text += '[[boundary]]\nwhere = "all"\nkind = "dirichlet"\nfield = "v"\nvalue = "0"\n'
    result = dtmgen.eigen(
        scene_file(tmp_path, text), SolveOptions(method="dtm4", order=6, spacing=0.05, eigen=EigenOptions(count=4))
    )
    listed = result.as_dict()["eigenvalues"]
    assert [sorted(v) for v in listed] == [["imag", "real"]] * 2
    assert np.allclose([v["imag"] for v in listed], [np.pi**2, 4 * np.pi**2], rtol=1e-6)
    assert all(abs(v["real"]) < 1e-9 for v in listed)


def test_a_node_set_too_coarse_for_its_order_is_warned_about():
    result = dtmgen.eigen("plate_modes", SolveOptions(method="dtm4", order=8, spacing=0.2, eigen=EigenOptions(count=2)))
    assert any("estimated errors above 1 %" in w for w in result.warnings)
    assert not dtmgen.eigen(
        "membrane_square", SolveOptions(method="dtm4", order=4, spacing=0.1, eigen=EigenOptions(count=2))
    ).warnings


HOLED = """
name = "holed"
coordinates = ["x", "y"]
fields = ["u"]
eigenvalue = "lam"
equations = ["diff(u, x, 2) + diff(u, y, 2) + lam*u = 0"]
[domain]
kind = "difference"
base = { kind = "box", bounds = [[0, 1], [0, 1]] }
hole = { kind = "disk", center = [0, 0], radius = 0.3 }
[[boundary]]
where = "all"
kind = "dirichlet"
field = "u"
value = "0"
"""


@pytest.mark.slow
def test_a_box_with_a_hole_and_a_cube(tmp_path):
    """No closed form with the hole: dtm4 and ssph agree within their estimated errors; the cube's
    6 pi^2 is a triple eigenvalue."""
    scene = scene_file(tmp_path, HOLED)
    dtm4 = dtmgen.eigen(scene, SolveOptions(method="dtm4", order=6, spacing=0.1, eigen=EigenOptions(count=3)))
    ssph = dtmgen.eigen(scene, SolveOptions(method="ssph", order=6, spacing=0.1, eigen=EigenOptions(count=3)))
    for a, b in zip(dtm4.ascending(), ssph.ascending(), strict=True):
        assert abs(a.value - b.value) <= 2 * (a.error + b.error)
    laplacian = "diff(u, x, 2) + diff(u, y, 2) + diff(u, z, 2) + lam*u = 0"
    text = STRING.format(name="cube", equation=laplacian).replace('["x"]', '["x", "y", "z"]')
    cube = scene_file(tmp_path, text.replace("[[0, 1]]", "[[0, 1], [0, 1], [0, 1]]"))
    result = dtmgen.eigen(
        cube, SolveOptions(method="dtm4", order=4, spacing=0.2, estimate=False, eigen=EigenOptions(count=4))
    )  # 3D: no order 5, 6
    assert np.all(relative(result, np.pi**2 * np.array([3, 6, 6, 6])) < 5e-2)  # 6.5e-3, 4.5e-2 on 6 x 6 x 6 nodes
    assert [m["multiplicity"] for m in result.as_dict()["modes"]] == [1, 3, 3, 3]
