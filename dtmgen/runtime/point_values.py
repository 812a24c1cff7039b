"""Values at points: every field and ``[derived]`` quantity at given points, from the local
expansion of the nearest node (the Taylor series each node carries, Eq. 4.4, evaluated at the
point's offset), the points checked to lie in the domain."""

from __future__ import annotations

import numpy as np

from ..options import OptionError


def parse_points(text: str, dimension: int | None = None) -> np.ndarray:
    """``"2,0; 1,1"`` as an array of points (``;`` between points, ``,`` between coordinates)."""
    rows = []
    for k, chunk in enumerate(str(text).split(";")):
        if not chunk.strip():
            continue
        try:
            row = [float(c) for c in chunk.split(",")]
        except ValueError:
            raise OptionError(f"--at point {k + 1} ({chunk.strip()!r}) is not comma-separated numbers") from None
        if not all(np.isfinite(row)):
            raise OptionError(f"--at point {k + 1} ({chunk.strip()!r}) has a coordinate that is not finite")
        rows.append(row)
    if not rows:
        raise OptionError('--at needs points, e.g. --at "2,0; 1,1"')
    if len({len(r) for r in rows}) != 1 or (dimension is not None and len(rows[0]) != dimension):
        want = f"{dimension} coordinates each" if dimension else "the same number of coordinates"
        raise OptionError(f"--at points must have {want}, got {text!r}")
    return np.array(rows)


def check_points(scene, points: np.ndarray) -> np.ndarray:
    """``points`` as an array, refused unless each has the scene's coordinates and lies in its domain."""
    points = np.atleast_2d(np.asarray(points, dtype=float))
    if points.shape[1] != scene.dimension:
        raise OptionError(f"--at points need {scene.dimension} coordinates each, got {points.shape[1]}")
    domain = scene.domain
    inside = domain.contains(points, 1e-9 * max(1.0, domain.scale))
    if not inside.all():
        k = int(np.flatnonzero(~inside)[0])
        raise OptionError(f"point {points[k].tolist()} lies outside the domain; give points in it (or on its boundary)")
    return points


def point_values(result, points) -> list[dict]:
    """``[{"point": [...], "values": {name: value}}]`` for each point: the fields, then the
    derived quantities, from the nearest node's fitted expansion."""
    scene = result.scene
    points = check_points(scene, points)
    fields = result.evaluate(points)
    values = {name: fields[:, i] for i, name in enumerate(scene.field_names)}
    for name in scene.derived_names:  # a compiled scene names them without SymPy; their expressions need it
        from .derived import derived_values

        values[name] = derived_values(result, name, points)
    return [
        {"point": points[k].tolist(), "values": {name: float(v[k]) for name, v in values.items()}}
        for k in range(len(points))
    ]
