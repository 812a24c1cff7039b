"""A grid so coarse that every node carries a Dirichlet row, on a scene with variable
coefficients (node-dependent reductions): nothing to fit, the result warns, no crash."""

import dtmgen
from dtmgen.options import SolveOptions


def test_every_node_dirichlet_with_variable_coefficients_warns_instead_of_crashing():
    # diffusion3d (k = exp(x y z)) at spacing 1: the 2 x 2 x 2 corners of the cube, all Dirichlet;
    # assembly's node-dependent known part reshaped an empty gather with -1 (ValueError)
    result = dtmgen.solve("diffusion3d", SolveOptions(method="dtm4", order=2, spacing=1.0))
    assert result.nodes.count == 8
    assert any("every node is a boundary node with a Dirichlet condition" in w for w in result.extra["warnings"])
