"""The thin-axis note (runtime/extent.py): its row count on a box grid whose steps differ per
axis, the refusals it rides on keeping their type and attributes, and a refusal a finer spacing
alone cures (fewer neighbours than unknowns) that takes it too."""

import pytest

import dtmgen
from dtmgen.options import SolveOptions
from dtmgen.runtime.linear import SolveError
from dtmgen.runtime.local_algebra import LocalSystemError
from dtmgen.runtime.nodes.grid import uniform_grid
from dtmgen.scene.loader import load_scene


@pytest.mark.parametrize("order", [2, 3])
def test_the_note_counts_a_grids_rows_where_its_steps_differ(order):
    scene = load_scene("plate")
    nodes = uniform_grid(scene, counts=(14, 3))  # 3 rows along y, 0.1 apart; 14 along x, 0.0769 apart
    with pytest.raises(SolveError) as refused:
        dtmgen.solve(scene, SolveOptions(method="dtm4", order=order, estimate=False), nodes=nodes)
    assert "only 3 rows along y" in str(refused.value)


def test_the_refusals_with_the_note_keep_their_type_and_attributes():
    with pytest.raises(LocalSystemError, match="only 3 rows along x") as refused:
        dtmgen.solve("poisson3d", SolveOptions(method="dtm4", order=4, spacing=0.5, estimate=False))
    assert type(refused.value) is LocalSystemError and refused.value.support_limited is True
    with pytest.raises(SolveError, match="only 3 rows along y") as singular:
        dtmgen.solve("plate", SolveOptions(method="dtm4", order=2, spacing=0.1, estimate=False))
    assert type(singular.value) is SolveError


def test_too_few_nodes_along_the_only_axis_names_a_finer_spacing():
    with pytest.raises(LocalSystemError) as refused:
        dtmgen.solve("bvp1d", SolveOptions(method="ssph", order=6, spacing=1.0, estimate=False))
    assert "only 3 rows along x" in str(refused.value) and "--spacing" in str(refused.value)
