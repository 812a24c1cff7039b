"""Refusals a finer spacing may cure name the axis along which the nodes lie in too few rows."""

import numpy as np
import pytest

import dtmgen
from dtmgen.options import SolveOptions
from dtmgen.runtime.extent import node_rows, thin_axis_note
from dtmgen.runtime.linear import SolveError
from dtmgen.runtime.local_algebra import LocalSystemError


def _grid(nx: int, ny: int, spacing: float) -> np.ndarray:
    x, y = np.meshgrid(np.arange(nx) * spacing, np.arange(ny) * spacing, indexing="ij")
    return np.column_stack([x.ravel(), y.ravel()])


def test_rows_are_a_grids_node_counts():
    extent, rows = node_rows(_grid(11, 3, 0.1), 0.1)
    assert np.allclose(extent, [1.0, 0.2])
    assert rows.tolist() == [11, 3]
    # scattered nodes: at most extent / spacing + 1 along each axis
    points = np.random.default_rng(0).uniform([0, 0], [1, 0.2], size=(200, 2))
    assert node_rows(points, 0.1)[1].tolist() == (np.rint(np.ptp(points, axis=0) / 0.1).astype(int) + 1).tolist()


def test_note_names_the_thin_axis_and_a_spacing_that_gives_enough_rows():
    note = thin_axis_note(_grid(11, 3, 0.1), 0.1, 3, ("x", "y"))
    assert "only 3 rows along y" in note and "order + 2 = 5" in note
    assert "--spacing 0.05 or finer" in note  # 0.2 / 4 gives 5 rows
    # the printed spacing is rounded down, so that it gives the rows it promises
    note = thin_axis_note(_grid(26, 6, 0.04), 0.04, 6, ("x", "y"))
    spacing = float(note.split("--spacing ")[1].split()[0])
    assert spacing <= 0.2 / 7 and np.rint(0.2 / spacing) + 1 >= 8


def test_no_note_where_every_axis_holds_enough_rows():
    assert thin_axis_note(_grid(11, 5, 0.05), 0.05, 3, ("x", "y")) is None
    assert thin_axis_note(_grid(1, 1, 0.1), 0.1, 3, ("x", "y")) is None


def test_a_singular_thin_plate_names_its_rows():
    # the plate is 0.2 high: spacing 0.1 leaves 3 rows, and its global system is singular
    with pytest.raises(
        SolveError, match=r"singular.*only 3 rows along y .*the rows 0\.1 apart.*--spacing 0\.05 or finer"
    ):
        dtmgen.solve("plate", SolveOptions(method="dtm4", order=3, spacing=0.1))


def test_a_rank_deficient_fit_names_its_rows():
    with pytest.raises(LocalSystemError, match=r"rank-deficient.*only 3 rows along x .*order \+ 2 = 6"):
        dtmgen.solve("biharmonic2d", SolveOptions(method="dtm4", order=4, spacing=0.5))
