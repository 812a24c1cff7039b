"""The known data of a scene must be finite doubles where the runtime evaluates them.

The DTM expands the right-hand sides and the boundary data in Taylor series about every node (the
source transforms ``F(k)`` of Eq. 4.4 and the boundary data's tangential transforms): a value that
overflows double precision (``exp(exp(exp(exp(x))))``: inf) or is undefined (``log(x - 3)`` on
``[0, 1]``: NaN; ``log(x)`` on the face ``x = 0``: -inf) would otherwise reach the local fits and the
global system as NaN, and end as a misleading "singular system". Each check names the datum (the
equation or the boundary part and its conditions), the node and its coordinates, the transform's
index and the value, and says which of the two it is. A :class:`~dtmgen.scene.SceneError`: the
scene's data are refused (exit status 2), nothing is solved.
"""

from __future__ import annotations

import numpy as np

from ..scene.errors import SceneError

#: Characters of an expression quoted in a message.
SHOWN = 120


def check_sources(scene, module, sources: np.ndarray | None, at: np.ndarray) -> None:
    """Refuse non-finite source transforms ``sources (N, n_s)`` evaluated at ``at (N, dim)``."""
    if sources is None or not sources.size:
        return
    bad = ~np.isfinite(sources)
    if not bad.any():
        return
    node, column = (int(v) for v in np.argwhere(bad)[0])
    equation, index = module.SOURCES[column]
    value = float(sources[node, column])
    text = _shown(scene.equations[equation]) if equation < len(scene.equations) else f"equation {equation}"
    count = int(bad.any(axis=1).sum())
    raise SceneError(
        f"equations[{equation}] ({text}): its known part (right-hand side) {_what(value)} at "
        f"{_at(scene, at[node])} (node {node}; its transform F{tuple(index)} is {value}; {count} node(s) in all): "
        "the DTM expands the data in a Taylor series about every node, so they must be finite doubles on the "
        f"closed domain; {_advice(value)}",
        where=scene.origin,
    )


def check_boundary_values(scene, module, nodes) -> dict[str, np.ndarray]:
    """Refuse non-finite boundary data at the boundary nodes of every part (``BOUNDARY_DATA``, as
    the assembly evaluates it: the boundary nodes only, a small share of the work); returns the
    data checked, by part, for the assembly to take (:func:`~dtmgen.runtime.assembly.global_rows`)."""
    checked = {}
    for p_index, part in enumerate(nodes.parts):
        data_fn = module.BOUNDARY_DATA.get(part)
        ids = np.flatnonzero(nodes.part == p_index)
        if data_fn is None or not ids.size:
            continue
        coords, normal = nodes.points[ids].T, nodes.normals[ids].T
        with np.errstate(all="ignore"):
            data = data_fn(*coords, *normal) if module.BOUNDARY_CURVED[part] else data_fn(*coords)
        data = np.asarray(data, dtype=float)
        check_boundary_data(scene, module, part, data, nodes.points[ids], ids)
        checked[part] = data
    return checked


def check_boundary_data(scene, module, part: str, data: np.ndarray, points: np.ndarray, nodes: np.ndarray) -> None:
    """Refuse non-finite boundary data ``data (n, n_b)`` of ``part`` at its nodes."""
    bad = ~np.isfinite(data)
    if not bad.any():
        return
    row, column = (int(v) for v in np.argwhere(bad)[0])
    value = float(data[row, column])
    kind, index = module.BOUNDARY_KIND[part][column], tuple(module.BOUNDARY_INDEX[part][column])
    conditions = "; ".join(_shown(eq) for bc in scene.conditions_on(part) for eq in bc.equations) or "its conditions"
    order = "its value" if not any(index) else f"its tangential transform of index {index}"
    count = int(bad.any(axis=1).sum())
    raise SceneError(
        f"the boundary data on part {part!r} ({conditions}; a {kind} row, {order}) {_what(value)} at "
        f"{_at(scene, points[row])} (node {int(nodes[row])}, {value}; {count} node(s) of the part in all): the data "
        f"must be finite doubles on the closed part, its ends included; {_advice(value)}",
        where=scene.origin,
    )


def _what(value: float) -> str:
    if np.isnan(value):
        return "is undefined (NaN)"
    return f"overflows double precision ({'+' if value > 0 else '-'}inf)"


def _advice(value: float) -> str:
    if np.isnan(value):
        return (
            "check the expression's domain (a logarithm or root of a negative number, 0/0) against the domain's bounds"
        )
    return (
        "a pole of the expression on the closed domain (log(x) at x = 0, 1/x) or a value beyond 1.8e308: move the "
        "domain off the singularity, or scale the data"
    )


def _at(scene, point) -> str:
    return ", ".join(f"{c} = {float(v):.6g}" for c, v in zip(scene.coordinates, point, strict=True))


def _shown(expr) -> str:
    text = str(expr)
    return text if len(text) <= SHOWN else text[: SHOWN - 3] + "..."
