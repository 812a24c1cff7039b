"""Domains: boxes, disks and their difference, with named boundary parts.

A part is *planar* (a box face: constant outward normal, the boundary equations also hold
for the tangential Taylor coefficients) or *curved* (a circle: the normal varies from node to
node, only the relation at the node itself holds). Geometry predicates take numpy arrays, so
node generation and classification stay batched.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp

from .errors import SceneError
from .expressions import check_name

#: Faces of a box: name -> (axis, side). Axis 0 is the first coordinate.
FACES: dict[str, tuple[int, int]] = {
    "left": (0, -1),
    "right": (0, 1),
    "bottom": (1, -1),
    "top": (1, 1),
    "front": (2, -1),
    "back": (2, 1),
}


def exact_number(v: object, where: str) -> sp.Rational:
    """A number from user input as an exact SymPy number (decimals become rationals)."""
    if isinstance(v, bool):
        raise SceneError("expected a number, got a boolean", where=where)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise SceneError("expected a finite number", where=where)
        return sp.Rational(repr(v))
    if isinstance(v, int):
        return sp.Integer(v)
    if isinstance(v, sp.Basic) and v.is_number and v.is_finite and v.is_real:
        return v if v.is_Rational else sp.nsimplify(v)
    raise SceneError(f"expected a number, got {v!r}", where=where)


class Domain:
    """Interface shared by every domain kind."""

    dimension: int
    parts: tuple[str, ...]

    @property
    def bounds(self) -> tuple[tuple[sp.Rational, sp.Rational], ...]:  # bounding box
        raise NotImplementedError

    def is_planar(self, part: str) -> bool:
        raise NotImplementedError

    def face(self, part: str) -> tuple[int, int]:
        """``(axis, side)`` of a planar part."""
        raise NotImplementedError

    def normal(self, part: str) -> tuple[int, ...]:
        """Constant outward normal of a planar part."""
        axis, side = self.face(part)
        return tuple(side if d == axis else 0 for d in range(self.dimension))

    def contains(self, points: np.ndarray, tol: float) -> np.ndarray:
        raise NotImplementedError

    def on_part(self, part: str, points: np.ndarray, tol: float) -> np.ndarray:
        raise NotImplementedError

    def normals(self, part: str, points: np.ndarray) -> np.ndarray:
        """Outward unit normals of ``part`` at points on it."""
        return np.tile(np.asarray(self.normal(part), dtype=float), (len(points), 1))

    def boundary_points(self, part: str, spacing: float) -> np.ndarray:
        """Points on a curved part at about ``spacing`` apart (planar parts come from grids)."""
        raise NotImplementedError

    def describe(self) -> dict:
        raise NotImplementedError


@dataclass(frozen=True)
class Box(Domain):
    """An axis-aligned box ``[a0, b0] x [a1, b1] x ...`` (1, 2 or 3 dimensions)."""

    box_bounds: tuple[tuple[sp.Rational, sp.Rational], ...]

    def __init__(self, bounds: Sequence[Sequence[object]]):
        rows = []
        for axis, pair in enumerate(bounds):
            if len(pair) != 2:
                raise SceneError(f"domain bounds[{axis}] must be [low, high]", where="domain")
            low, high = (exact_number(v, f"domain bounds[{axis}]") for v in pair)
            if not low < high:
                raise SceneError(f"domain bounds[{axis}] = [{low}, {high}]: low must be below high", where="domain")
            rows.append((low, high))
        if not 1 <= len(rows) <= 3:
            raise SceneError("a box has 1, 2 or 3 pairs of bounds", where="domain")
        object.__setattr__(self, "box_bounds", tuple(rows))
        # float copies for the array tests (not fields: equality and hashing use the exact bounds)
        lows, highs = (np.array([float(v) for v in side]) for side in zip(*rows, strict=True))
        lows.flags.writeable = highs.flags.writeable = False  # shared by every call: read-only
        object.__setattr__(self, "_float_bounds", (lows, highs))

    @property
    def bounds(self):
        return self.box_bounds

    @property
    def dimension(self) -> int:
        return len(self.box_bounds)

    @property
    def parts(self) -> tuple[str, ...]:
        return tuple(name for name, (axis, _) in FACES.items() if axis < self.dimension)

    def is_planar(self, part: str) -> bool:
        return True

    def face(self, part: str) -> tuple[int, int]:
        return FACES[part]

    def _arrays(self):
        return self._float_bounds

    def contains(self, points, tol):
        lows, highs = self._arrays()
        inside = np.ones(len(points), dtype=bool)
        for axis in range(points.shape[1]):  # one coordinate at a time: 3-4x faster than (N, dim) masks
            column = points[:, axis]
            inside &= (column >= lows[axis] - tol) & (column <= highs[axis] + tol)
        return inside

    def on_part(self, part, points, tol):
        lows, highs = self._arrays()
        axis, side = FACES[part]
        target = lows[axis] if side < 0 else highs[axis]
        return (np.abs(points[:, axis] - target) <= tol) & self.contains(points, tol)

    def describe(self) -> dict:
        return {"kind": "box", "bounds": [[str(a), str(b)] for a, b in self.box_bounds]}


@dataclass(frozen=True)
class Disk(Domain):
    """A disk (2D) with one curved part, its circle."""

    center: tuple[sp.Rational, sp.Rational]
    radius: sp.Rational
    part: str = "circle"

    def __init__(self, center: Sequence[object], radius: object, part: str = "circle"):
        if len(center) != 2:
            raise SceneError("a disk is two-dimensional: center = [x, y]", where="domain")
        object.__setattr__(self, "center", tuple(exact_number(c, "domain center") for c in center))
        r = exact_number(radius, "domain radius")
        if not r > 0:
            raise SceneError(f"disk radius must be positive, got {r}", where="domain")
        object.__setattr__(self, "radius", r)
        object.__setattr__(self, "part", check_name(part, "domain.part", "boundary part"))

    dimension = 2

    @property
    def parts(self):
        return (self.part,)

    @property
    def bounds(self):
        (cx, cy), r = self.center, self.radius
        return ((cx - r, cx + r), (cy - r, cy + r))

    def is_planar(self, part):
        return False

    def _r(self, points):
        c = np.array([float(v) for v in self.center])
        return np.linalg.norm(points - c, axis=1), c

    def contains(self, points, tol):
        r, _ = self._r(points)
        return r <= float(self.radius) + tol

    def on_part(self, part, points, tol):
        r, _ = self._r(points)
        return np.abs(r - float(self.radius)) <= tol

    def normals(self, part, points):
        r, c = self._r(points)
        return (points - c) / r[:, None]

    def boundary_points(self, part, spacing):
        n = max(8, int(math.ceil(2 * math.pi * float(self.radius) / spacing)))
        t = 2 * math.pi * np.arange(n) / n
        c = np.array([float(v) for v in self.center])
        return c + float(self.radius) * np.stack([np.cos(t), np.sin(t)], axis=-1)

    def describe(self):
        return {"kind": "disk", "center": [str(v) for v in self.center], "radius": str(self.radius), "part": self.part}


@dataclass(frozen=True)
class Difference(Domain):
    """A box minus a disk (a plate with a hole): the box's faces plus the hole's circle."""

    base: Box
    hole: Disk

    def __post_init__(self):
        if not isinstance(self.base, Box) or not isinstance(self.hole, Disk) or self.base.dimension != 2:
            raise SceneError("a difference domain is a 2D box minus a disk", where="domain")
        check_name(self.hole.part, "domain.hole.part", "boundary part")
        if self.hole.part in self.base.parts:
            raise SceneError(f"the hole's part name {self.hole.part!r} clashes with a box face", where="domain")

    dimension = 2

    @property
    def parts(self):
        return (*self.base.parts, self.hole.part)

    @property
    def bounds(self):
        return self.base.bounds

    def is_planar(self, part):
        return part != self.hole.part

    def face(self, part):
        return self.base.face(part)

    def _outside_hole(self, points, tol):
        r, _ = self.hole._r(points)
        return r >= float(self.hole.radius) - tol

    def contains(self, points, tol):
        return self.base.contains(points, tol) & self._outside_hole(points, tol)

    def on_part(self, part, points, tol):
        if part == self.hole.part:
            return self.hole.on_part(part, points, tol) & self.base.contains(points, tol)
        return self.base.on_part(part, points, tol) & self._outside_hole(points, tol)

    def normals(self, part, points):
        if part == self.hole.part:
            return -self.hole.normals(part, points)  # outward from the domain: into the hole
        return self.base.normals(part, points)

    def boundary_points(self, part, spacing):
        pts = self.hole.boundary_points(part, spacing)
        return pts[self.base.contains(pts, 1e-12)]

    def describe(self):
        return {"kind": "difference", "base": self.base.describe(), "hole": self.hole.describe()}


def sample_points(domain: Domain, part: str | None = None, per_axis: int = 9) -> tuple[np.ndarray, np.ndarray]:
    """Points of the closed domain (``part=None``) or of one boundary part, with the outward
    normals (zero inside): a tensor grid of ``per_axis`` points per axis over the bounding box,
    ends included, kept where it lies in the domain (or on the part), plus points along curved
    parts. For checks of coefficients and data before anything is generated."""
    lows = np.array([float(a) for a, _ in domain.bounds])
    highs = np.array([float(b) for _, b in domain.bounds])
    axes = [np.linspace(lo, hi, per_axis) for lo, hi in zip(lows, highs, strict=True)]
    grid = np.stack([m.ravel() for m in np.meshgrid(*axes, indexing="ij")], axis=-1)
    tol = 1e-9 * max(1.0, float(np.max(highs - lows)))
    step = float(np.min(highs - lows)) / (per_axis - 1)
    curved = [p for p in domain.parts if not domain.is_planar(p)]
    if part is None:
        points = grid[domain.contains(grid, tol)]
        if curved:
            points = np.vstack([points, *(domain.boundary_points(p, step) for p in curved)])
        return points, np.zeros_like(points)
    if domain.is_planar(part):
        points = grid[domain.on_part(part, grid, tol)]
    else:
        points = domain.boundary_points(part, step)
    return points, domain.normals(part, points)
