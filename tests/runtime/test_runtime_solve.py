"""Solving: manufactured solutions with observed rates, thesis cells, clear errors, the CLI."""

import json

import numpy as np
import pytest
import sympy as sp

from dtmgen import Box, Scene, SceneError, SolveOptions, boundary_equations, dirichlet, load_scene
from dtmgen.cli import main
from dtmgen.runtime import LocalSystemError, SolveError, solve, uniform_grid


def manufactured(dim: int, zeroth_order: bool = True) -> Scene:
    xs = sp.symbols("x y z")[:dim]
    u = sp.Function("u")(*xs)
    exact = {
        1: sp.sin(2 * xs[0]) + xs[0] ** 2,
        2: sp.exp(xs[0]) * sp.sin(xs[-1]),
        3: sp.sin(xs[0]) * sp.cos(xs[1 % dim]) * sp.exp(xs[-1]),
    }[dim]
    lhs = sum(u.diff(x, 2) for x in xs) + (u if zeroth_order else 0)
    rhs = sum(exact.diff(x, 2) for x in xs) + (exact if zeroth_order else 0)
    return Scene(
        name=f"mms{dim}",
        coordinates=xs,
        fields=(u,),
        equations=[sp.Eq(lhs, rhs)],
        domain=Box([[0, 1]] * dim),
        boundary=[dirichlet("all", u, exact)],
        exact={u: exact},
    )


def rates(scene, spacings, **kwargs):
    errors = [solve(scene, SolveOptions(spacing=h, **kwargs)).l2_error_percent for h in spacings]
    return errors, [np.log2(errors[i] / errors[i + 1]) for i in range(len(errors) - 1)]


@pytest.mark.parametrize(
    "dim,spacings,method,order,minimum",
    [
        (1, (0.1, 0.05, 0.025), "ssph", 2, 1.7),
        (1, (0.1, 0.05, 0.025), "dtm3", 2, 1.8),
        (1, (0.1, 0.05, 0.025), "dtm2", 2, 1.8),
        (1, (0.1, 0.05, 0.025), "dtm4", 4, 3.5),
        (2, (0.2, 0.1, 0.05), "ssph", 2, 2.0),
        (2, (0.2, 0.1, 0.05), "dtm3", 2, 2.0),
        (2, (0.2, 0.1, 0.05), "dtm2", 2, 2.0),
        (2, (0.2, 0.1, 0.05), "dtm4", 4, 4.0),
        (3, (0.25, 0.125), "ssph", 2, 2.0),
        (3, (0.25, 0.125), "dtm4", 2, 1.7),
        (3, (0.25, 0.125), "dtm4", 4, 3.5),
    ],
)
def test_manufactured_solutions_converge_at_the_expected_rate(dim, spacings, method, order, minimum):
    errors, observed = rates(
        manufactured(dim), spacings, method=method, order=order, kernel="rsgf", rho=4.0 if dim < 3 else 3.0
    )
    assert min(observed) > minimum, (errors, observed)


def test_dtm1_is_inconsistent_where_supports_are_cut_by_the_boundary():
    """Moving the data's derivatives onto the kernel by parts drops a boundary term: with a
    zeroth-order term in the PDE the DTM-I error does not decrease (docs/methods.md)."""
    errors, observed = rates(manufactured(2), (0.2, 0.1, 0.05), method="dtm1", order=2)
    assert errors[-1] > 0.3 and max(observed) < 0.5


def test_thesis_cells_are_reproduced():
    # SSPH within 5 % of Table 5.5 and Table 6.3 (RSGF); DTM-III within 30 %
    assert solve("laplace2d", SolveOptions(method="ssph", order=2, spacing=1.0)).l2_error_percent == pytest.approx(
        8.4205, rel=0.05
    )
    assert solve("poisson2d", SolveOptions(method="ssph", order=2, spacing=0.25)).l2_error_percent == pytest.approx(
        2.6664, rel=0.05
    )
    assert solve(
        "laplace2d", SolveOptions(method="dtm3", order=3, terms=6, spacing=0.25)
    ).l2_error_percent == pytest.approx(1.0541, rel=0.3)
    assert solve("poisson2d", SolveOptions(method="dtm3", order=2, spacing=0.5)).l2_error_percent == pytest.approx(
        5.6586, rel=0.3
    )
    # the CSRBF tables: DTM I with Revised Gauss-IV, the thesis's best on poisson2d
    assert solve(
        "poisson2d", SolveOptions(method="dtm1", order=2, spacing=0.25, kernel="revised-gauss-iv", rho=2.0)
    ).l2_error_percent == pytest.approx(0.5553, rel=0.01)


@pytest.mark.parametrize("nodes", [5, 20, 100])
@pytest.mark.parametrize("method", ["dtm2", "dtm3"])
def test_bvp1d_with_six_terms_is_exact_to_rounding(method, nodes):
    result = solve("bvp1d", SolveOptions(method=method, order=5, kernel="rsgf", rho=2.0, nodes=nodes))
    assert result.l2_error_percent < 1e-8


def test_order_8_beats_the_thesis_best_on_poisson2d_by_far():
    result = solve("poisson2d", SolveOptions(method="dtm4", order=8, spacing=0.25, kernel="rsgf", rho=5.0))
    assert result.l2_error_percent < 1e-4 and result.nodes.count == 629


def test_qr_svd_and_normal_equations_agree_where_all_are_well_conditioned():
    qr = solve("poisson2d", SolveOptions(method="ssph", order=2, spacing=0.5, local_solve="qr"))
    svd = solve("poisson2d", SolveOptions(method="ssph", order=2, spacing=0.5, local_solve="svd"))
    normal = solve("poisson2d", SolveOptions(method="ssph", order=2, spacing=0.5))  # the default
    assert np.allclose(qr.values, svd.values, rtol=1e-12, atol=1e-14)
    assert np.allclose(normal.values, svd.values, rtol=1e-12, atol=1e-14)
    # qr and normal report the 1-norm condition of the same triangular factor R (QR's, or the Cholesky
    # factor of R^T R), within a factor of the unknowns (6) of the SVD's 2-norm one
    assert normal.max_local_condition == pytest.approx(qr.max_local_condition, rel=1e-9)
    assert svd.max_local_condition / 6 <= qr.max_local_condition <= 6 * svd.max_local_condition


def test_too_few_neighbours_names_the_node_and_the_remedy():
    with pytest.raises(LocalSystemError) as err:  # a corner node's support is a quarter of the ball
        solve("poisson2d", SolveOptions(method="ssph", order=4, spacing=1.0, kernel="rsgf", rho=3))
    text = str(err.value)
    assert "node" in text and "neighbour" in text and "increase the h factor or rho" in text and "[" in text


def test_a_support_too_small_for_any_node_is_refused_before_generating(monkeypatch):
    from dtmgen.codegen import cache

    monkeypatch.setattr(cache, "generate", lambda *a, **k: pytest.fail("generated a module it could not use"))
    with pytest.raises(LocalSystemError, match=r"order 4 has 15 local unknowns.*rho = 1.5 holds at most 9 neighbours"):
        solve("poisson2d", SolveOptions(method="ssph", order=4, spacing=1.0, kernel="rsgf", rho=1.5))


def test_ill_conditioned_local_system_names_its_condition_number():
    with pytest.raises(LocalSystemError, match=r"condition number .* \(limit 1e\+12(\)|; it is rank-deficient\))"):
        solve("poisson2d", SolveOptions(method="dtm4", order=8, spacing=0.25, kernel="rsgf", rho=4.0))


def test_pure_neumann_problem_is_refused_before_generation_naming_the_free_constant():
    x, y = sp.symbols("x y")
    u = sp.Function("u")(x, y)
    nx, ny = sp.symbols("nx ny")
    scene = Scene(
        name="neumann",
        coordinates=(x, y),
        fields=(u,),
        equations=[sp.Eq(u.diff(x, 2) + u.diff(y, 2), 0)],
        domain=Box([[0, 1], [0, 1]]),
        boundary=[boundary_equations("all", [sp.Eq(nx * u.diff(x) + ny * u.diff(y), 0)])],
    )
    with pytest.raises(SceneError, match=r"do not determine the solution: u = 1 .*condition on the value"):
        solve(scene, SolveOptions(method="dtm4", order=2, spacing=0.25))


def test_neumann_and_robin_manufactured_solutions_on_a_box():
    x, y = sp.symbols("x y")
    u = sp.Function("u")(x, y)
    nx, ny = sp.symbols("nx ny")
    exact = sp.exp(x) * sp.sin(y)
    flux = nx * exact.diff(x) + ny * exact.diff(y)
    scene = Scene(
        name="robin",
        coordinates=(x, y),
        fields=(u,),
        equations=[sp.Eq(u.diff(x, 2) + u.diff(y, 2), 0)],
        domain=Box([[0, 1], [0, 1]]),
        boundary=[
            dirichlet("all", u, exact),
            boundary_equations("right", [sp.Eq(nx * u.diff(x) + ny * u.diff(y), flux.subs({nx: 1, ny: 0}))]),
            boundary_equations(
                "top", [sp.Eq(nx * u.diff(x) + ny * u.diff(y) + 2 * u, (flux + 2 * exact).subs({nx: 0, ny: 1}))]
            ),
        ],
        exact={u: exact},
    )
    errors, observed = rates(scene, (0.2, 0.1, 0.05), method="dtm4", order=3)
    assert errors[-1] < 1e-3 and min(observed) > 1.5


def test_solution_evaluates_between_nodes():
    result = solve("poisson2d", SolveOptions(method="dtm4", order=6, spacing=0.5, kernel="rsgf", rho=4.0))
    pts = np.array([[1.3, 2.2], [3.1, 7.7]])
    assert np.allclose(result.evaluate(pts)[:, 0], np.sin(pts[:, 0]) * np.cos(pts[:, 1]), atol=1e-4)
    dx = result.evaluate(pts, (1, 0))[:, 0]
    assert np.allclose(dx, np.cos(pts[:, 0]) * np.cos(pts[:, 1]), atol=1e-3)


def test_cli_solve_writes_the_json_the_issue_names(tmp_path, capsys):
    out = tmp_path / "r.json"
    code = main(
        [
            "solve",
            "poisson2d",
            "--method",
            "dtm3",
            "--order",
            "2",
            "--spacing",
            "0.5",
            "--json",
            str(out),
            "--plot",
            str(tmp_path / "p.png"),
        ]
    )
    assert code == 0 and (tmp_path / "p.png").stat().st_size > 1000
    data = json.loads(out.read_text())
    for key in (
        "nodes",
        "unknowns",
        "method",
        "order",
        "terms",
        "kernel",
        "l2_error_percent",
        "max_local_condition",
        "residual",
        "timings",
    ):
        assert key in data
    assert set(data["timings"]) >= {"generate", "neighbours", "assemble", "solve", "total"}
    assert data["nodes"] == 171


def test_cli_solve_spacing_fraction_and_clear_kernel_errors(capsys):
    assert main(["solve", "plate", "--method", "ssph", "--order", "2", "--spacing", "1/15"]) == 0
    assert "64 nodes" in capsys.readouterr().out
    assert main(["solve", "poisson2d", "--method", "dtm3", "--order", "2", "--spacing", "1", "--kernel", "linear"]) == 3
    assert "no continuous first derivative" in capsys.readouterr().err


def test_blocked_local_fits_match_one_block(monkeypatch):
    from dtmgen.runtime import local

    whole = {
        m: solve("poisson2d", SolveOptions(method=m, order=4, spacing=0.5)) for m in ("ssph", "dtm1", "dtm3", "dtm4")
    }
    monkeypatch.setattr(local, "CHUNK", 37)  # 171 nodes in five blocks
    for m, reference in whole.items():
        blocked = solve("poisson2d", SolveOptions(method=m, order=4, spacing=0.5))
        assert np.allclose(blocked.values, reference.values, rtol=1e-12, atol=1e-14)
        assert blocked.max_local_condition == pytest.approx(reference.max_local_condition)


def test_timings_split_the_local_work():
    t = solve("poisson2d", SolveOptions(method="dtm3", order=2, spacing=0.5)).timings
    assert {"generate", "neighbours", "kernel", "local_solve", "assembly", "assemble", "solve", "total"} <= set(t)
    assert t["assemble"] == pytest.approx(t["kernel"] + t["local_solve"] + t["assembly"], rel=0.05, abs=2e-3)


def test_cli_profile_prints_the_stages(capsys):
    assert main(["solve", "poisson2d", "--method", "dtm3", "--order", "2", "--spacing", "1", "--profile"]) == 0
    out = capsys.readouterr().out
    assert "where the time goes" in out and "local_solve" in out and "hot functions" in out


def test_iterative_solvers_agree_with_the_direct_one():
    direct = solve("poisson2d", SolveOptions(method="dtm4", order=4, spacing=0.25, solver="direct"))
    for solver in ("amg", "gmres", "bicgstab"):
        other = solve("poisson2d", SolveOptions(method="dtm4", order=4, spacing=0.25, solver=solver))
        assert other.extra["solver"] == solver and other.extra["iterations"] > 0
        assert np.allclose(other.values, direct.values, rtol=0, atol=1e-8 * np.abs(direct.values).max())


@pytest.mark.parametrize(("method", "order"), [("ssph", 2), ("dtm2", 2), ("dtm3", 2)])
def test_a_grid_band_order_narrows_the_band_and_solves_as_rcm(method, order):
    """The plate's 61 x 13 grid numbered across its 13 rows: a narrower band than reverse
    Cuthill-McKee's (139 -> 105 for SSPH), and the same solution to rounding."""
    from dtmgen.runtime import discretise
    from dtmgen.runtime.linear import banded_form, solve_linear, unknown_order

    scene = load_scene("plate")
    d = discretise(scene, SolveOptions(method=method, order=order), nodes=uniform_grid(scene, counts=(61, 13)))
    assert d.band_order is not None and np.array_equal(np.sort(d.band_order), np.arange(d.nodes.count))
    _, kl_rcm, ku_rcm, _ = banded_form(d.matrix, None)
    _, kl, ku, _ = banded_form(d.matrix, None, unknown_order(d.band_order, 2))
    assert kl + ku < 0.8 * (kl_rcm + ku_rcm)
    grid = solve_linear(d.matrix, d.rhs, "banded", fields=2, band_order=d.band_order)
    rcm = solve_linear(d.matrix, d.rhs, "banded", fields=2)
    scale = np.abs(rcm.values).max()
    np.testing.assert_allclose(grid.values, rcm.values, rtol=0, atol=1e-9 * scale)
    assert grid.residual < max(1e-12, 10 * rcm.residual) and grid.condition == pytest.approx(rcm.condition, rel=0.5)
    with pytest.raises(ValueError, match="band order for 793 unknowns"):
        banded_form(d.matrix, None, d.band_order)  # a node order where an unknown order is due
    twice = unknown_order(d.band_order, 2)
    twice[1] = twice[0]
    with pytest.raises(ValueError, match="exactly once"):
        banded_form(d.matrix, None, twice)


def test_the_grid_band_order_puts_the_axis_with_the_least_offset_fastest():
    from dtmgen.runtime.nodes import Lattice

    # reach 10 along x (fine steps), 1 along y: x fastest (offset 10 + 100) beats y fastest (1 + 10 * 50)
    fine_x = Lattice((0.0, 0.0), (0.1, 1.0), (100, 50)).band_order(1.0)
    assert np.array_equal(fine_x, np.arange(5000))
    # reach 1 along x, 10 along y: y fastest, so the second node is (0, 1), index 100
    fine_y = Lattice((0.0, 0.0), (1.0, 0.1), (100, 50)).band_order(1.0)
    assert fine_y[:3].tolist() == [0, 100, 200] and np.array_equal(np.sort(fine_y), np.arange(5000))


@pytest.mark.slow
def test_banded_and_sparse_lu_agree_and_direct_picks_by_band():
    import scipy.sparse as sps

    from dtmgen.runtime import discretise
    from dtmgen.runtime.linear import solve_linear

    d = discretise("poisson2d", SolveOptions(method="dtm2", order=2, spacing=0.25))
    banded = solve_linear(d.matrix, d.rhs, "banded")
    sparse = solve_linear(d.matrix, d.rhs, "superlu")
    assert (banded.solver, sparse.solver) == ("banded", "superlu")
    assert np.allclose(banded.values, sparse.values, rtol=0, atol=1e-10 * np.abs(sparse.values).max())
    assert banded.residual < 1e-13 and banded.condition == pytest.approx(sparse.condition, rel=0.5)
    assert solve_linear(d.matrix, d.rhs, "direct").solver == "banded"  # narrow, dense band
    # scattered nodes (RCM's band; SuperLU in its symmetric mode): the two still agree
    from dtmgen.runtime import jittered_grid

    j = discretise(
        "poisson2d", SolveOptions(method="dtm3", order=2), nodes=jittered_grid(load_scene("poisson2d"), 0.25, 0.3)
    )
    a, b = solve_linear(j.matrix, j.rhs, "banded"), solve_linear(j.matrix, j.rhs, "superlu")
    assert np.allclose(a.values, b.values, rtol=0, atol=1e-10 * np.abs(b.values).max()) and b.residual < 1e-13
    # a random sparse matrix has no narrow band in any order: the direct solver takes SuperLU
    rng = np.random.default_rng(0)
    A = (sps.random(3000, 3000, density=0.002, random_state=2) + 5 * sps.eye(3000)).tocsr()
    wide = solve_linear(A, rng.normal(size=3000), "direct")
    assert wide.solver == "superlu" and wide.residual < 1e-12


def test_auto_takes_amg_for_one_field_and_ilu_for_systems_above_the_direct_limit(monkeypatch):
    from dtmgen.runtime import linear, uniform_grid
    from dtmgen.scene import load_scene

    monkeypatch.setattr(linear, "DIRECT_LIMIT", 100)
    scalar = solve("poisson2d", SolveOptions(method="dtm3", order=2, spacing=0.25))
    system = solve(
        "plate", SolveOptions(method="dtm3", order=2), nodes=uniform_grid(load_scene("plate"), counts=(31, 7))
    )
    assert scalar.extra["solver"] == "amg" and system.extra["solver"] == "gmres"
    for r in (scalar, system):
        direct = solve(r.scene, SolveOptions(method="dtm3", order=2, solver="direct"), nodes=r.nodes)
        assert np.allclose(r.values, direct.values, rtol=0, atol=1e-8 * np.abs(direct.values).max())


def test_the_banded_lu_sees_a_singular_matrix():
    import scipy.sparse as sps

    from dtmgen.runtime.linear import solve_linear

    A = sps.diags([np.ones(50), np.ones(49)], [0, 1]).tolil()
    A[10, :] = 0.0  # an empty equation: exactly singular
    A[10, 10] = 0.0
    with pytest.raises(SolveError, match="singular"):
        solve_linear(A.tocsr(), np.ones(50), "banded")
    A = sps.eye(50).tolil()
    A[3, 3], A[4, 3] = 0.0, 1.0  # columns 3 and 4 equal
    with pytest.raises(SolveError, match="singular"):
        solve_linear(A.tocsr(), np.ones(50), "banded")


def test_a_krylov_solve_that_does_not_converge_is_an_error():
    import scipy.sparse as sps

    from dtmgen.runtime.linear import solve_linear

    rng = np.random.default_rng(0)
    A = sps.random(300, 300, density=0.02, random_state=1) + sps.eye(300) * 1e-9
    with pytest.raises(SolveError, match="did not converge"):
        solve_linear(A.tocsr(), rng.normal(size=300), "gmres", maxiter=2)


def test_a_second_solve_reuses_the_module_without_the_pipeline(monkeypatch):
    from dtmgen.codegen import cache as api

    first = api.cached_module("poisson2d", 6)

    def no_pipeline(*args, **kwargs):
        raise AssertionError("a warm start must not run the generation pipeline")

    monkeypatch.setattr(api, "generate", no_pipeline)
    assert api.cached_module("poisson2d", 6) is first  # the same module object, no regeneration
    api._LOADED.clear()
    assert api.cached_module("poisson2d", 6).SCENE_HASH == first.SCENE_HASH  # from the cache file, no pipeline


@pytest.mark.parametrize("scene", ["poisson2d", "plate"])
def test_pattern_sharing_gives_the_fits_of_every_node_on_its_own(scene):
    """Nodes sharing a neighbour pattern share one factorisation; switching sharing off (every
    node its own pattern) must give the same solution, for every method and with sources."""
    from dtmgen.runtime import local

    kwargs = {"spacing": 0.5} if scene == "poisson2d" else {"spacing": 1 / 15}
    shared = {
        m: solve(scene, SolveOptions(method=m, order=2 if scene == "plate" else 4, **kwargs)) for m in local.METHODS
    }

    for m, reference in shared.items():
        alone = solve(scene, SolveOptions(method=m, order=2 if scene == "plate" else 4, share_patterns=False, **kwargs))
        scale = np.abs(reference.values).max()
        assert np.allclose(alone.values, reference.values, rtol=0, atol=1e-10 * scale), m
        column = np.abs(reference.coefficients).max(axis=0) + 1e-300  # each Taylor coefficient's own scale
        assert np.all(np.abs(alone.coefficients - reference.coefficients).max(axis=0) <= 1e-8 * column), m
        # mirror images share their representative's condition: the 1-norm condition of R moves with
        # the column order a mirror permutes (within k^2 for k unknowns), the rest is the same fit
        k = reference.coefficients.shape[1]
        assert reference.max_local_condition / k**2 <= alone.max_local_condition <= reference.max_local_condition * k**2
        exact = solve(
            scene,
            SolveOptions(method=m, order=2 if scene == "plate" else 4, share_mirrors=False, **kwargs),
        )
        assert alone.max_local_condition == pytest.approx(exact.max_local_condition, rel=1e-9)


def test_uniform_grids_store_few_local_operators_and_jittered_ones_all():
    from dtmgen.runtime import discretise, jittered_grid, uniform_grid
    from dtmgen.scene import load_scene

    scene = load_scene("poisson2d")
    grid = discretise(scene, SolveOptions(method="dtm3", order=4), nodes=uniform_grid(scene, spacing=0.125))
    assert len(grid.fits.patterns) < grid.nodes.count / 10  # 2409 nodes
    alone = discretise(
        scene, SolveOptions(method="dtm3", order=4, share_patterns=False), nodes=uniform_grid(scene, spacing=0.125)
    )
    assert len(alone.fits.patterns) == alone.nodes.count
    jittered = discretise(scene, SolveOptions(method="dtm3", order=4), nodes=jittered_grid(scene, 0.125, 0.2))
    interior = jittered.nodes.part < 0
    assert len(np.unique(jittered.fits.pattern[interior])) == interior.sum()  # no false sharing


def test_discretise_returns_the_system_that_solve_solves():
    import scipy.sparse.linalg as spla

    from dtmgen.runtime import discretise

    d = discretise("poisson2d", SolveOptions(method="dtm4", order=4, spacing=0.25))
    r = solve("poisson2d", SolveOptions(method="dtm4", order=4, spacing=0.25))
    assert np.abs(abs(d.matrix).max(axis=1).toarray().ravel() - 1).max() < 1e-15  # equilibrated rows
    assert np.allclose(spla.spsolve(d.matrix.tocsc(), d.rhs), r.values.ravel(), rtol=0, atol=1e-12)
    assert {"scene", "generate", "neighbours", "kernel", "local_solve", "assembly"} <= set(d.timings)


def test_row_equilibration_refuses_an_empty_row_by_node():
    import scipy.sparse as sps

    from dtmgen.runtime.solver import equilibrate_rows

    A = sps.csr_matrix(np.array([[2.0, -4.0, 0, 0], [0, 0, 0, 0], [0, 0, 3.0, 0], [0, 0, 0, -0.5]]))
    with pytest.raises(SolveError, match="global row 1 \\(node 0\\) is empty"):
        equilibrate_rows(A, fields=2)
    A[1, 1] = 10.0
    scaled, scale = equilibrate_rows(A, fields=2)
    assert np.allclose(scale, [0.25, 0.1, 1 / 3, 2.0])
    assert np.allclose(abs(scaled).max(axis=1).toarray().ravel(), 1.0)
    assert A[0, 1] == -4.0  # the input is left alone


def test_one_norm_is_the_largest_column_sum_of_magnitudes():
    import scipy.sparse as sps
    import scipy.sparse.linalg as spla

    from dtmgen.runtime.linear import norm_1

    A = sps.random(80, 60, density=0.1, random_state=3, format="csr")
    A.data -= 0.5
    assert np.isclose(norm_1(A), spla.norm(A, 1), rtol=1e-14)
    assert norm_1(sps.csr_matrix((5, 5))) == 0.0


def test_row_equilibration_in_blocks_and_in_place_agree(monkeypatch):
    import scipy.sparse as sps

    from dtmgen.runtime import solver

    A = sps.random(300, 300, density=0.05, random_state=1, format="csr") + sps.eye(300, format="csr")
    A.data -= 0.5  # both signs, so the largest magnitude is sometimes a negative entry
    expected = np.abs(A).max(axis=1).toarray().ravel()
    copy, scale = solver.equilibrate_rows(A)
    monkeypatch.setattr(solver, "_ROW_BLOCK", 7)  # many blocks, the last one partial
    B = A.copy()
    same, scale_b = solver.equilibrate_rows(B, in_place=True)
    assert same is B and np.array_equal(scale, scale_b) and np.allclose(1 / scale, expected)
    assert np.array_equal(same.toarray(), copy.toarray())
    assert np.allclose(abs(same).max(axis=1).toarray().ravel(), 1.0)


def test_negligible_entries_are_dropped_in_blocks_and_rows_stay_sorted(monkeypatch):
    import scipy.sparse as sps

    from dtmgen.runtime import negligible, solver

    rng = np.random.default_rng(4)
    A = sps.random(200, 200, density=0.1, random_state=5, format="csr") + sps.eye(200, format="csr")
    A.data -= 0.5
    A, _ = solver.equilibrate_rows(A)
    tiny = rng.random(A.nnz) < 0.3  # a third of the entries pushed to or below the unit roundoff
    A.data[tiny] = rng.choice([0.0, 2.0**-53, -(2.0**-54), 2.0**-60], tiny.sum())
    kept = ~tiny & (np.abs(A.data) > 2.0**-53)
    expected = A.toarray() * (np.abs(A.toarray()) > 2.0**-53)
    monkeypatch.setattr(negligible, "_ENTRY_BLOCK", 97)  # many blocks, the last one partial
    before = A.nnz
    assert negligible.drop_negligible(A) == before - kept.sum()
    assert A.nnz == kept.sum() and np.array_equal(A.toarray(), expected)
    assert np.abs(A.data).min() > 2.0**-53 and A.has_sorted_indices
    assert negligible.drop_negligible(A) == 0  # nothing left to drop


def test_dropping_negligible_entries_narrows_the_band_and_keeps_the_solution(monkeypatch):
    """laplace2d's SSPH rows give zero weight to the neighbours at exactly the support radius
    (rsgf, rho = 4, on a grid of spacing 1/4): dropped, the band narrows from 4 grid rows to 3
    (68 -> 53) and the solution changes only at round-off."""
    from dtmgen.runtime import discretise, solver
    from dtmgen.runtime.linear import banded_form

    d = discretise("laplace2d", SolveOptions(method="ssph", order=2, spacing=0.25))
    _, kl, ku, _ = banded_form(d.matrix, None, d.band_order)
    assert (kl, ku) == (53, 53) and np.abs(d.matrix.data).min() > 2.0**-53
    pruned = solve("laplace2d", SolveOptions(method="ssph", order=2, spacing=0.25))
    monkeypatch.setattr(solver, "drop_negligible", lambda matrix: 0)
    full = solve("laplace2d", SolveOptions(method="ssph", order=2, spacing=0.25))
    assert np.abs(pruned.values - full.values).max() <= 1e-13 * np.abs(full.values).max()
    assert pruned.extra["global_condition"] == pytest.approx(full.extra["global_condition"], rel=1e-6)


def test_pattern_sharing_on_a_rounded_1d_grid_differs_only_at_round_off():
    """1000 nodes on [0, 1]: the coordinates carry rounding of 1e-13 in offsets scaled by h, so
    shared operators are off by that much; the solutions agree to 1e-10 relative."""
    shared = solve("bvp1d", SolveOptions(method="dtm3", order=8, nodes=1000))
    alone = solve("bvp1d", SolveOptions(method="dtm3", order=8, nodes=1000, share_patterns=False))
    assert np.abs(shared.values - alone.values).max() <= 1e-10 * np.abs(alone.values).max()
    assert shared.l2_error_percent < 1e-7 and alone.l2_error_percent < 1e-7


@pytest.mark.parametrize("method", ["ssph", "dtm1", "dtm3", "dtm4"])
def test_local_fits_in_threaded_blocks_equal_one_block(monkeypatch, method):
    from dtmgen.runtime import local

    whole = solve("poisson2d", SolveOptions(method=method, order=2, spacing=0.25))
    monkeypatch.setattr(local, "CHUNK", 50)  # 13 blocks, 12 of them over the thread pool
    blocked = solve("poisson2d", SolveOptions(method=method, order=2, spacing=0.25))
    assert np.array_equal(whole.values, blocked.values)
    assert np.array_equal(whole.coefficients, blocked.coefficients)


def test_exact_values_are_remembered_read_only_per_node_set(monkeypatch):
    from collections import OrderedDict

    from dtmgen.runtime import result as result_module

    monkeypatch.setattr(result_module, "_EXACT_MEMO", OrderedDict())
    monkeypatch.setattr(result_module, "_EXACT_MEMO_SIZE", 2)
    scene = load_scene("poisson2d")
    points = np.array([[0.5, 1.0], [2.0, 3.0]])
    first = result_module.exact_values(scene, points)
    assert np.allclose(first[:, 0], np.sin(points[:, 0]) * np.cos(points[:, 1]))
    assert result_module.exact_values(scene, points.copy()) is first and not first.flags.writeable
    moved = points + 0.25
    assert np.allclose(result_module.exact_values(scene, moved)[:, 0], np.sin(moved[:, 0]) * np.cos(moved[:, 1]))
    result_module.exact_values(scene, points + 0.5)
    assert len(result_module._EXACT_MEMO) == 2  # bounded: the least recently used entry went


def test_discretisation_records_its_basis_family_for_the_solver():
    from dtmgen.runtime import discretise
    from dtmgen.runtime.linear import solve_linear

    ssph = discretise("poisson2d", SolveOptions(method="ssph", order=2, spacing=0.5))
    assert (
        ssph.family == "ssph"
        and discretise("poisson2d", SolveOptions(method="dtm3", order=2, spacing=0.5)).family == "dtm"
    )
    with pytest.raises(ValueError, match="unknown basis family 'fem'"):
        solve_linear(ssph.matrix, ssph.rhs, "amg", family="fem")
    amg = solve_linear(ssph.matrix, ssph.rhs, "amg", family="ssph")  # smoothed aggregation for SSPH
    assert amg.residual < 1e-8 and np.allclose(amg.values, solve_linear(ssph.matrix, ssph.rhs, "direct").values)


def test_amg_for_ssph_on_scattered_nodes_is_smoothed_aggregation():
    """SSPH's collocated rows on quasi-random nodes: classical AMG (the dtm family's flavour)
    crawls (150+ GMRES iterations at 3731 nodes, no convergence at 10^5), smoothed aggregation,
    which ``amg`` takes for the ssph family, needs a fraction of that."""
    from dtmgen.runtime import discretise, quasi_random
    from dtmgen.runtime.linear import solve_linear

    scene = load_scene("poisson2d")
    d = discretise(scene, SolveOptions(method="ssph", order=2, rho=4.0), nodes=quasi_random(scene, 0.1))
    as_ssph = solve_linear(d.matrix, d.rhs, "amg", family=d.family)
    as_dtm = solve_linear(d.matrix, d.rhs, "amg", family="dtm")
    assert as_ssph.residual < 1e-8 and as_ssph.iterations * 2 < as_dtm.iterations


def test_auto_falls_back_to_superlu_where_its_krylov_solve_does_not_converge(monkeypatch):
    import scipy.sparse as sps

    from dtmgen.runtime import linear

    rng = np.random.default_rng(0)
    A = (sps.random(300, 300, density=0.02, random_state=1) + sps.eye(300)).tocsr()
    b = rng.normal(size=300)
    monkeypatch.setattr(linear, "DIRECT_LIMIT", 10)  # auto takes a Krylov solve here
    result = linear.solve_linear(A, b, "auto", fields=2, maxiter=2)
    assert result.solver == "superlu" and "did not converge" in result.fallback
    assert np.allclose(A @ result.values, b)
    monkeypatch.setattr(linear, "FALLBACK_LIMIT", 10)  # too large for the fallback: the error as before
    with pytest.raises(SolveError, match="did not converge"):
        linear.solve_linear(A, b, "auto", fields=2, maxiter=2)
