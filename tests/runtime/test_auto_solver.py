"""``auto``'s choice below DIRECT_LIMIT: the direct LU where its band is narrow, AMG-GMRES to
AUTO_KRYLOV_TOLERANCE for one field where the banded LU's work grows past the Krylov solve's (3D
grids' bands are planes of nodes), with the values of the direct solve to rounding."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sps

from dtmgen import SolveOptions
from dtmgen.runtime import discretise, linear
from dtmgen.runtime.linear import band_widths, banded_form, fill_band, fits_band, krylov_pays, unknown_order


def _system(scene: str, **options):
    return discretise(scene, SolveOptions(estimate=False, **options))


def test_band_widths_and_fill_give_the_banded_form():
    d = _system("poisson2d", method="dtm4", order=4, spacing=0.5)
    order = unknown_order(d.band_order, 1)
    widths = band_widths(d.matrix, order)
    permutation, kl, ku, ab = banded_form(d.matrix, None, order)
    assert (widths.kl, widths.ku) == (kl, ku) and np.array_equal(widths.permutation, permutation)
    assert widths.bytes == ab.nbytes and widths.work == len(permutation) * kl * (kl + ku)
    assert fits_band(widths, None)
    assert np.array_equal(fill_band(band_widths(d.matrix, order))[3], ab)
    again = banded_form(d.matrix, None, widths=band_widths(d.matrix, order))
    assert np.array_equal(again[3], ab) and np.array_equal(again[0], permutation)


def test_auto_takes_amg_on_a_3d_grid_with_the_direct_values_and_the_lu_on_a_2d_one():
    cube = _system("poisson3d", method="dtm4", order=4, spacing=1 / 14)  # 3375 nodes, a plane of them a band
    plane = _system("poisson2d", method="dtm4", order=4, spacing=0.25)
    wide = band_widths(cube.matrix, unknown_order(cube.band_order, 1))
    narrow = band_widths(plane.matrix, unknown_order(plane.band_order, 1))
    assert krylov_pays(wide, "dtm") and not krylov_pays(narrow, "dtm")
    auto = linear.solve_linear(
        cube.matrix, cube.rhs, "auto", fields=1, family="dtm", band_order=cube.band_order, derivative_order=2
    )
    direct = linear.solve_linear(cube.matrix, cube.rhs, "direct", fields=1, band_order=cube.band_order)
    assert auto.solver == "amg" and direct.solver == "banded"
    assert auto.residual <= linear.AUTO_KRYLOV_TOLERANCE  # not the Krylov default's 1e-10
    assert np.linalg.norm(auto.values - direct.values) <= 1e-12 * np.linalg.norm(direct.values)
    flat = linear.solve_linear(
        plane.matrix, plane.rhs, "auto", fields=1, family="dtm", band_order=plane.band_order, derivative_order=2
    )
    assert flat.solver == "banded" and flat.condition is not None


def test_a_small_3d_grid_keeps_the_lu_for_the_krylov_solves_fixed_cost():
    cube = _system("poisson3d", method="dtm4", order=4, spacing=1 / 8)  # 729 nodes: a wide band, little work
    widths = band_widths(cube.matrix, unknown_order(cube.band_order, 1))
    assert widths.work > linear.KRYLOV_WORK_PER_ENTRY["dtm"] * cube.matrix.nnz  # the per-entry part alone: AMG
    assert not krylov_pays(widths, "dtm")
    result = linear.solve_linear(
        cube.matrix, cube.rhs, "auto", fields=1, family="dtm", band_order=cube.band_order, derivative_order=2
    )
    assert result.solver == "banded"


def test_ssph_rows_need_a_wider_band_than_the_dtm_family_before_amg():
    d = _system("poisson2d", method="ssph", order=2, spacing=0.04)  # 22 826 nodes
    widths = band_widths(d.matrix, unknown_order(d.band_order, 1))
    assert krylov_pays(widths, "dtm") and not krylov_pays(widths, "ssph")


def test_systems_of_fields_keep_the_direct_lu(monkeypatch):
    monkeypatch.setattr(linear, "KRYLOV_FIXED_WORK", 0.0)
    monkeypatch.setattr(linear, "KRYLOV_WORK_PER_ENTRY", {"dtm": 0.0, "ssph": 0.0})
    plate = _system("plate", method="dtm4", order=2, spacing=1 / 15)
    result = linear.solve_linear(
        plate.matrix, plate.rhs, "auto", fields=2, family="dtm", band_order=plate.band_order, derivative_order=2
    )
    assert result.solver == "banded"


def test_auto_falls_back_to_the_banded_lu_where_its_amg_does_not_converge(monkeypatch):
    monkeypatch.setattr(linear, "KRYLOV_FIXED_WORK", 0.0)
    monkeypatch.setattr(linear, "KRYLOV_WORK_PER_ENTRY", {"dtm": 0.0, "ssph": 0.0})
    rng = np.random.default_rng(0)
    A = (sps.random(300, 300, density=0.02, random_state=1) + sps.eye(300)).tocsr()
    b = rng.normal(size=300)
    result = linear.solve_linear(A, b, "auto", fields=1, maxiter=2, derivative_order=2)
    assert result.fallback and "amg did not converge" in result.fallback
    assert result.solver in result.fallback and result.solver in ("banded", "superlu")
    assert np.allclose(A @ result.values, b)


def test_a_preconditioner_that_breaks_down_is_a_fallback_or_a_solve_error_not_a_crash(monkeypatch):
    """pyamg's coarsest level can go non-finite on an ill-conditioned matrix (SSPH at h factor 3 on
    4 x 10^4 nodes: its pseudo-inverse refuses NaN with a ValueError)."""
    from dtmgen.runtime import SolveError

    def broken(*args, **kwargs):
        raise ValueError("array must not contain infs or NaNs")

    monkeypatch.setattr(linear, "amg_preconditioner", broken)
    d = _system("poisson2d", method="dtm4", order=2, spacing=0.5)
    monkeypatch.setattr(linear, "KRYLOV_FIXED_WORK", 0.0)
    monkeypatch.setattr(linear, "KRYLOV_WORK_PER_ENTRY", {"dtm": 0.0, "ssph": 0.0})
    result = linear.solve_linear(d.matrix, d.rhs, "auto", fields=1, band_order=d.band_order, derivative_order=2)
    assert result.solver == "banded" and "broke down (ValueError: array must not" in result.fallback
    with pytest.raises(SolveError, match="amg did not converge: its preconditioner broke down"):
        linear.solve_linear(d.matrix, d.rhs, "amg", fields=1)


def test_fourth_order_and_unknown_orders_keep_the_lu(monkeypatch):
    """AMG does not serve fourth-order rows; a caller that does not say the order gets the LU."""
    monkeypatch.setattr(linear, "KRYLOV_FIXED_WORK", 0.0)
    monkeypatch.setattr(linear, "KRYLOV_WORK_PER_ENTRY", {"dtm": 0.0, "ssph": 0.0})
    d = _system("poisson2d", method="dtm4", order=2, spacing=0.5)
    for order in (4, None):
        result = linear.solve_linear(d.matrix, d.rhs, "auto", band_order=d.band_order, derivative_order=order)
        assert result.solver == "banded"
    assert linear.solve_linear(d.matrix, d.rhs, "auto", band_order=d.band_order, derivative_order=2).solver == "amg"


def test_a_solve_on_a_3d_grid_takes_amg_and_a_biharmonic_one_the_lu():
    from dtmgen.runtime import solve

    cube = solve("poisson3d", SolveOptions(method="dtm4", order=4, spacing=1 / 14))
    assert cube.extra["solver"] == "amg" and cube.extra["solver_fallback"] is None
    plate = solve("biharmonic2d", SolveOptions(method="dtm4", order=4, spacing=1 / 64))
    assert plate.extra["solver"] == "banded"
