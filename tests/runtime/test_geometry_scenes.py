"""The shipped scenes of the new domain kinds: each converges at about its order with dtm4
(exact solutions), NAFEMS LE1's sigma_yy at D is within 1 % of 92.7 MPa, Lame's hoop stress at
the bore is 5/3 p, and the imported meshes (2D and 3D) and the 3D box minus a ball solve."""

import numpy as np
import pytest

from dtmgen import SolveOptions, load_scene, solve
from dtmgen.scene import shipped_scene_names

NEW = ("lshape", "ellipse_robin", "lame", "nafems_le1", "block_cavity", "bracket", "bored_block")


def test_the_new_scenes_are_shipped_and_load():
    for name in NEW:
        assert name in shipped_scene_names()
        load_scene(name)


@pytest.mark.parametrize("name", ["lshape", "ellipse_robin", "lame", "bracket"])
def test_dtm4_converges_at_about_order_4(name):
    errors = [
        solve(name, SolveOptions(method="dtm4", order=4, spacing=h, estimate=False)).l2_error_percent
        for h in (0.1, 0.05)
    ]
    assert np.log2(errors[0] / errors[1]) > 3.3, errors


def test_nafems_le1_sigma_yy_at_d_within_one_percent():
    result = solve("nafems_le1", SolveOptions(method="dtm4", order=4, spacing=0.05, estimate=False))
    (at,) = result.at([[2.0, 0.0]])
    assert at["values"]["syy"] == pytest.approx(92.7, rel=0.01)


def test_lame_hoop_stress_at_the_bore():
    result = solve("lame", SolveOptions(method="dtm4", order=4, spacing=0.05, estimate=False))
    (at,) = result.at([[0.0, 1.0]])  # at (0, a) the hoop stress is sigma_xx
    assert at["values"]["sxx"] == pytest.approx(5 / 3, rel=1e-3)


def test_block_minus_ball_in_3d_converges():
    errors = [
        solve("block_cavity", SolveOptions(method="dtm4", order=2, spacing=h, estimate=False)).l2_error_percent
        for h in (0.4, 0.2)
    ]
    assert errors[1] < 0.1 and np.log2(errors[0] / errors[1]) > 2.0, errors


@pytest.mark.slow
def test_imported_tetrahedral_mesh_converges_at_about_order_4():
    """``bored_block``: a gmsh tetrahedral mesh's block with a bore, Neumann top (planar) and bore
    (curved, each node's normal from the mesh): dtm4 order 4 from spacing 0.2 to 0.1 (measured
    0.0198 -> 0.00129 %, rate 3.9)."""
    errors = [
        solve("bored_block", SolveOptions(method="dtm4", order=4, spacing=h, estimate=False)).l2_error_percent
        for h in (0.2, 0.1)
    ]
    assert errors[1] < 5e-3 and np.log2(errors[0] / errors[1]) > 3.3, errors
