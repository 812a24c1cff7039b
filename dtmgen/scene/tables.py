"""Reading the tables of a scene file that steady and transient scenes share: the top-level keys,
lists of names and the ``[domain]`` table (docs/geometry.md). The loader (:mod:`.loader`) and the
transient reader (:mod:`.time`) both build on these; neither imports the other's internals."""

from __future__ import annotations

from pathlib import Path

from .domains import Box, Difference, Disk, Domain
from .errors import SceneError
from .names import check_name

#: The keys that make a scene transient (docs/transient.md).
TIME_KEYS = ("time", "initial", "initial_rate")
KNOWN_KEYS = {
    "name",
    "coordinates",
    "fields",
    "parameters",
    "derived",
    "equations",
    "domain",
    "boundary",
    "exact",
    "guess",
    "description",
    "eigenvalue",
    "exact_eigenvalues",
}


#: The keys of a ``[[boundary]]`` entry of each kind, and an example of the entry (README, "Scene files").
BOUNDARY_KEYS = {
    "dirichlet": (("where", "kind", "field", "value", "label"), 'field = "u", value = "x*y"'),
    "equation": (("where", "kind", "equations", "label"), 'equations = ["nx*diff(u, x) + ny*diff(u, y) = 0"]'),
}


def check_boundary_keys(entry: dict, kind: str, where: str) -> None:
    """Refuse a ``[[boundary]]`` entry of ``kind`` with keys it does not take, naming them, the
    keys it takes and an example (:data:`BOUNDARY_KEYS`)."""
    known, example = BOUNDARY_KEYS[kind]
    extra = set(entry) - set(known)
    if extra:
        article = "an" if kind[0] in "aeiou" else "a"
        raise SceneError(
            f"unknown keys {sorted(extra)} for {article} {kind} entry; it takes {', '.join(known)} (e.g. {example})",
            where=where,
        )


def read_domain(raw: object, where: str, symbols: dict | None = None, folder: Path | None = None) -> Domain:
    """``kind = "box" | "disk" | "polygon" | "implicit" | "union" | "intersection" | "difference" |
    "mesh" | "nodes"`` (docs/geometry.md); ``symbols`` are the coordinates and the parameters
    (with their values) an implicit domain's inequalities may use, ``folder`` the scene file's,
    against which a mesh or node file's path is read."""
    from .domains import Intersection, NodeCloud, Polygon, Union, mesh_domain

    if not isinstance(raw, dict):
        raise SceneError("domain must be a table with a kind", where=where)
    kind = raw.get("kind")
    known = DOMAIN_KEYS.get(kind)
    if known is not None:
        extra = set(raw) - known - {"kind"}
        if extra:
            raise SceneError(f"unknown keys {sorted(extra)} for a {kind} domain; it takes {sorted(known)}", where=where)
    if kind == "box":
        bounds = raw.get("bounds")
        if not isinstance(bounds, list) or not all(isinstance(b, list) for b in bounds):
            raise SceneError("bounds must be a list of [low, high] pairs", where=f"{where}.bounds")
        return Box(bounds)
    if kind == "disk":
        center, radius = raw.get("center"), raw.get("radius")
        if not isinstance(center, list) or radius is None:
            raise SceneError("a disk needs center = [x, y] and radius", where=where)
        return Disk(center, radius, check_name(raw.get("part", "circle"), f"{where}.part", "boundary part"))
    if kind == "polygon":
        holes = raw.get("holes", [])
        if not isinstance(holes, list) or not all(isinstance(h, dict) for h in holes):
            raise SceneError(
                "holes must be a list of tables { vertices = [...], edges = [...] }", where=f"{where}.holes"
            )
        for k, hole in enumerate(holes):
            extra = set(hole) - {"vertices", "edges"}
            if extra:
                raise SceneError(
                    f"unknown keys {sorted(extra)}; a hole takes vertices and edges", where=f"{where}.holes[{k}]"
                )
        if "edges" not in raw:
            raise SceneError(
                "a polygon needs edges = [...], the part of the edge from each vertex to the next", where=where
            )
        return Polygon(
            raw.get("vertices"), raw["edges"], [(h.get("vertices"), h.get("edges")) for h in holes], where=where
        )
    if kind == "implicit":
        return read_implicit(raw, where, symbols or {})
    if kind in ("union", "intersection"):
        items = raw.get("domains")
        if not isinstance(items, list) or len(items) < 2:
            raise SceneError(f"a {kind} needs domains = [ {{...}}, {{...}} ], two or more", where=f"{where}.domains")
        children = [read_domain(d, f"{where}.domains[{i}]", symbols, folder) for i, d in enumerate(items)]
        return (Union if kind == "union" else Intersection)(children, where=where)
    if kind == "difference":
        base = read_domain(raw.get("base"), f"{where}.base", symbols, folder)
        if "hole" in raw and "holes" in raw:
            raise SceneError("give hole = {...} or holes = [...], not both", where=where)
        if "holes" in raw:
            items = raw["holes"]
            if not isinstance(items, list) or not items:
                raise SceneError("holes must be a list of domain tables", where=f"{where}.holes")
            holes = [read_domain(d, f"{where}.holes[{i}]", symbols, folder) for i, d in enumerate(items)]
            hole = holes[0] if len(holes) == 1 else Union(holes, where=f"{where}.holes")
        else:
            hole = read_domain(raw.get("hole"), f"{where}.hole", symbols, folder)
            if isinstance(hole, Disk) and "part" not in raw.get("hole", {}):
                hole = Disk(hole.center, hole.radius, "hole")
        return Difference(base, hole, where=where)
    if kind in ("mesh", "nodes"):
        file = raw.get("file")
        if not isinstance(file, str) or not file:
            raise SceneError(f'a {kind} domain needs file = "path" (relative to the scene file)', where=where)
        return (mesh_domain if kind == "mesh" else NodeCloud)(file, folder=folder, where=where)
    raise SceneError(
        f"unknown domain kind {kind!r}; supported: {sorted(DOMAIN_KEYS)} (docs/geometry.md)", where=f"{where}.kind"
    )


#: The keys each domain kind takes (besides ``kind``).
DOMAIN_KEYS = {
    "box": {"bounds"},
    "disk": {"center", "radius", "part"},
    "polygon": {"vertices", "edges", "holes"},
    "implicit": {"bounds", "parts"},
    "union": {"domains"},
    "intersection": {"domains"},
    "difference": {"base", "hole", "holes"},
    "mesh": {"file"},
    "nodes": {"file"},
}


def read_implicit(raw: dict, where: str, symbols: dict) -> Domain:
    """An implicit domain: each part an inequality in the coordinates and parameters (their
    values substituted), parsed by the eval-free expression reader."""
    from .domains import Implicit
    from .domains.implicit import split_inequality
    from .expressions import Namespace, parse_expression

    parts = raw.get("parts")
    if not isinstance(parts, dict) or not parts:
        raise SceneError(
            'an implicit domain needs [domain.parts] with name = "inequality" (e.g. outer = "x^2/4 + y^2 <= 1")',
            where=f"{where}.parts",
        )
    coordinates = symbols.get("_coordinates", ())
    values = symbols.get("_values", {})
    namespace = Namespace(symbols={k: v for k, v in symbols.items() if not k.startswith("_")}, coordinates=coordinates)
    relations = {}
    for name, text in parts.items():
        key = f"{where}.parts.{name}"
        check_name(name, key, "boundary part")
        lhs, op, rhs = split_inequality(text, key)
        left = parse_expression(lhs, namespace, where=key)
        right = parse_expression(rhs, namespace, where=key)
        g = (left - right) if op.startswith("<") else (right - left)
        relations[name] = g.xreplace(values)
    bounds = raw.get("bounds")
    if not isinstance(bounds, list) or not all(isinstance(b, list) for b in bounds):
        raise SceneError("bounds must be a list of [low, high] pairs containing the domain", where=f"{where}.bounds")
    if len(bounds) != len(coordinates):
        raise SceneError(
            f"bounds has {len(bounds)} pairs for the {len(coordinates)} coordinates {[c.name for c in coordinates]}",
            where=f"{where}.bounds",
        )
    return Implicit(bounds, relations, coordinates, where=where)


def string_list(raw: object, where: str) -> list[str]:
    if not isinstance(raw, list) or not raw or not all(isinstance(s, str) for s in raw):
        raise SceneError("expected a non-empty list of names", where=where)
    return raw
