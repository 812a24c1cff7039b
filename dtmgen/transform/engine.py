"""Apply the DTM theorems to a whole scene: its PDEs and its boundary equations."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import sympy as sp

from ..scene.model import NORMALS, Scene
from .relations import TransformedEquation
from .series import NonlinearEquation, has_field_function
from .terms import decompose


@dataclass(frozen=True)
class BoundaryEquation:
    """A transformed boundary equation on one face, with the face's normal substituted."""

    part: str
    kind: str
    condition: int  # index of the [[boundary]] entry
    equation: TransformedEquation
    axes: tuple[int, ...]  # tangential axes: its relations hold for indices along them


@dataclass(frozen=True)
class SceneTransform:
    """The transformed PDEs of a scene and its boundary equations per boundary part."""

    scene: Scene
    numeric: bool
    pde: tuple[TransformedEquation, ...]
    boundary: Mapping[str, tuple[BoundaryEquation, ...]]

    @property
    def order(self) -> int:
        """Highest derivative order in the PDEs."""
        return max(eq.order for eq in self.pde)

    @property
    def is_linear(self) -> bool:
        return all(eq.is_linear for eq in self.pde)


def transform(scene: Scene, *, numeric: bool = False) -> SceneTransform:
    """Transform every equation of ``scene``.

    With ``numeric=True`` the parameters are replaced by their (exact) values first, as
    code generation needs; otherwise they stay symbolic, as in the thesis's Eq. 5.51.
    """
    fields = scene.fields
    coords = scene.coordinates
    names = scene.field_names

    def prepare(eq: sp.Eq) -> sp.Expr:
        expr = eq.lhs - eq.rhs
        return scene.substitute_parameters(expr) if numeric else expr

    pde = []
    for i, eq in enumerate(scene.equations):
        where = f"{scene.origin}: equations[{i}]"
        expr = prepare(eq)
        if has_field_function(expr.doit(), fields):  # exp(u), sqrt(u), 1/u, ...: relations from the series
            pde.append(NonlinearEquation(f"equations[{i}]", f"pde{i}", expr, coords, fields, names))
            continue
        terms, source = decompose(expr, coords, fields, where=where)
        if not terms:
            raise ValueError(f"{where}: equation has no field term")
        pde.append(TransformedEquation(f"equations[{i}]", f"pde{i}", terms, source, coords, names))

    boundary: dict[str, tuple[BoundaryEquation, ...]] = {}
    for part in scene.domain.parts:
        if scene.domain.is_planar(part):
            # a face: constant normal, relations along the tangential axes (Eq. 5.17, 5.53)
            axis, _ = scene.domain.face(part)
            normal = dict(zip(NORMALS, scene.domain.normal(part), strict=False))
            tangential = tuple(d for d in range(scene.dimension) if d != axis)
        else:
            # a curve: the normal stays symbolic (it varies along the part), only index 0 holds
            normal, tangential = {}, ()
        items = []
        for bc in scene.conditions_on(part):
            i = scene.boundary.index(bc)
            for j, eq in enumerate(bc.equations):
                where = f"{scene.origin}: boundary[{i}].equations[{j}]"
                expr = prepare(eq).xreplace(normal)
                terms, source = decompose(expr, coords, fields, where=where)
                if not terms:
                    raise ValueError(f"{where}: on part {part!r} the equation loses every field term")
                label = f"{part}: boundary[{i}].equations[{j}]"
                key = f"bc_{part}_{i}_{j}"
                te = TransformedEquation(label, key, terms, source, coords, names)
                items.append(BoundaryEquation(part, bc.kind, i, te, tangential))
        boundary[part] = tuple(items)
    return SceneTransform(scene, numeric, tuple(pde), MappingProxyType(boundary))


def transform_boundary_general(scene: Scene) -> list[tuple[int, int, TransformedEquation]]:
    """Boundary equations with the normal kept symbolic (for display, e.g. Eq. 5.53)."""
    out = []
    for i, bc in enumerate(scene.boundary):
        for j, eq in enumerate(bc.equations):
            where = f"{scene.origin}: boundary[{i}].equations[{j}]"
            terms, source = decompose(eq.lhs - eq.rhs, scene.coordinates, scene.fields, where=where)
            te = TransformedEquation(
                f"boundary[{i}].equations[{j}]",
                f"bc{i}_{j}",
                terms,
                source,
                scene.coordinates,
                scene.field_names,
            )
            out.append((i, j, te))
    return out
