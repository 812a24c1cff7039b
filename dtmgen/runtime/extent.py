"""Whether the nodes lie in too few rows along an axis for the order asked for.

A polynomial of degree ``p`` in one coordinate is fixed by its values at ``p + 1`` distinct values
of that coordinate; where a node set holds few rows along an axis (a thin plate at a coarse
spacing: the plate scene, 0.2 high, holds 3 rows at spacing 0.1), a support has few distinct
values along it to take in, a boundary node's one-sided support fewest, and the local fits may
turn rank-deficient or the global system singular whatever the support. :func:`thin_axis_note`
names an axis with fewer than ``order + 2`` rows in a refusal, with the spacing that gives that
many. It is a note on a refusal a finer spacing may cure (too few neighbours for the unknowns, a
fit refused for its conditioning on every support tried, a singular global system:
:mod:`dtmgen.runtime.solver`), not a rule: DTM-IV's reduced basis solves some thin domains below
``order + 2`` rows.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def node_rows(points: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """The extent of ``points`` along each axis and the rows they lie in: the distinct coordinate
    values along the axis (to a millionth of ``spacing``), at most ``extent / spacing + 1`` (rounded,
    what scattered nodes at that spacing hold). On a grid whose steps differ per axis (its
    ``spacing`` the smallest) the distinct values are its node counts."""
    if not len(points):
        return np.zeros(points.shape[1]), np.zeros(points.shape[1], dtype=int)
    extent = np.ptp(points, axis=0)
    rows = np.rint(extent / spacing).astype(int) + 1
    quantum = 1e-6 * spacing
    distinct = [len(np.unique(np.rint((points[:, a] - points[:, a].min()) / quantum))) for a in range(points.shape[1])]
    return extent, np.minimum(rows, distinct)


def thin_axis_note(points: np.ndarray, spacing: float, order: int, coordinates: Sequence[str]) -> str | None:
    """A clause naming the axis along which ``points`` (the nodes in the domain, at one
    ``spacing``) lie in fewer than ``order + 2`` rows, and the spacing that gives that many; None
    where every axis holds enough (module docstring)."""
    if not spacing > 0 or len(points) < 2:
        return None
    extent, rows = node_rows(points, spacing)
    need = order + 2
    axis = int(np.argmin(rows))
    if rows[axis] >= need or not extent[axis] > 0:
        return None
    name = coordinates[axis] if axis < len(coordinates) else f"axis {axis}"
    finer = extent[axis] / (need - 1)
    apart = extent[axis] / (rows[axis] - 1)
    return (
        f"the nodes lie in only {rows[axis]} rows along {name} (the domain is {extent[axis]:g} across, the rows "
        f"{apart:.3g} apart), fewer than order + 2 = {need}: --spacing {_below(finer)} or finer gives {need}, or "
        "lower the --order"
    )


def _below(value: float) -> str:
    """``value`` printed to three digits, rounded down (a spacing at most ``value``)."""
    digits = 3 - int(np.floor(np.log10(value))) - 1
    scale = 10.0**digits
    return f"{np.floor(value * scale * (1 + 1e-12)) / scale:g}"
