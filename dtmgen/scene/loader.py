"""The TOML front door: read a scene file (or a shipped scene by name) into a :class:`Scene`."""

from __future__ import annotations

import tomllib
from pathlib import Path

import sympy as sp

from .domains import exact_number
from .errors import SceneError
from .expressions import (
    MAX_EXPANDED_SERIES_TERMS,
    MAX_SERIES_TERMS,
    Namespace,
    check_name,
    parse_equation,
    parse_expression,
)
from .files import resolve_scene_path, shipped_scene_names  # noqa: F401  (SymPy-free, re-exported)
from .model import NORMALS, BoundaryCondition, Scene
from .tables import KNOWN_KEYS, TIME_KEYS, check_boundary_keys, read_domain, string_list
from .time import TransientScene, transient_from_mapping

_LOADED: dict[Path, tuple[str, Scene]] = {}  # path -> (its text, the scene built from it)


def load_scene(spec: str | Path) -> Scene | TransientScene:
    """Load a scene from a TOML file path or a shipped scene name: a steady :class:`Scene`, or a
    :class:`~dtmgen.scene.time.TransientScene` where the file has a ``[time]`` table.

    Scenes are immutable, so a file whose text is unchanged since it was last loaded in this
    process gives the same ``Scene`` object again (no second parse; repeated ``solve("name")``
    calls in a sweep pay the parse once)."""
    path = resolve_scene_path(spec)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(f"cannot read scene file: {exc}", where=str(path)) from None
    key = path.resolve()
    known = _LOADED.get(key)
    if known is not None and known[0] == text:
        return known[1]
    scene = scene_from_toml(text, origin=path.name, folder=path.parent)
    _LOADED[key] = (text, scene)
    return scene


def scene_from_toml(text: str, origin: str = "<toml>", folder: Path | None = None) -> Scene | TransientScene:
    """Build a scene from TOML text (the shape documented in the README); ``folder`` is where a
    mesh or node file the domain names is read from (the scene file's folder)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"not valid TOML: {exc}", where=origin) from None
    return scene_from_mapping(data, origin, folder)


def scene_from_mapping(data: dict, origin: str, folder: Path | None = None) -> Scene | TransientScene:
    """A scene from a parsed TOML table; one with ``[time]``, ``[initial]`` or ``[initial_rate]``
    is transient (read by :func:`dtmgen.scene.time.transient_from_mapping`)."""
    if any(key in data for key in TIME_KEYS):
        return transient_from_mapping(data, origin, folder)
    unknown = set(data) - KNOWN_KEYS
    if unknown:
        raise SceneError(
            f"unknown top-level keys {sorted(unknown)}; known keys are {sorted(KNOWN_KEYS)}",
            where=origin,
        )
    for key in ("name", "coordinates", "fields", "equations", "domain", "boundary"):
        if key not in data:
            raise SceneError(f"missing required key {key!r}", where=origin)

    check_name(data["name"], f"{origin}: name", "scene name")  # every name before any expression is read
    coordinates = string_list(data["coordinates"], f"{origin}: coordinates")
    fields = string_list(data["fields"], f"{origin}: fields")
    for n in coordinates:
        check_name(n, f"{origin}: coordinates", "coordinate")
    for n in fields:
        check_name(n, f"{origin}: fields", "field")
    eigenvalue = data.get("eigenvalue")
    if eigenvalue is not None:
        check_name(eigenvalue, f"{origin}: eigenvalue", "eigenvalue")
    seen: dict[str, str] = {}
    for kind, names in (
        ("coordinates", coordinates),
        ("fields", fields),
        ("parameters", list(data.get("parameters", {}) or {})),
        ("eigenvalue", [] if eigenvalue is None else [eigenvalue]),
    ):
        for n in names:
            if n in seen:
                raise SceneError(
                    f"name {n!r} is declared twice (as {seen[n]} and as {kind})", where=f"{origin}: {kind}"
                )
            seen[n] = kind
    coords = tuple(sp.Symbol(c) for c in coordinates)
    params_raw = data.get("parameters", {})
    if not isinstance(params_raw, dict):
        raise SceneError("parameters must be a table name = number", where=f"{origin}: parameters")
    for n in params_raw:
        check_name(n, f"{origin}: parameters", "parameter")
    derived_raw = data.get("derived", {})
    if not isinstance(derived_raw, dict):
        raise SceneError("derived must be a table name = expression", where=f"{origin}: derived")
    for k in derived_raw:
        check_name(k, f"{origin}: derived", "derived quantity")
    params = {sp.Symbol(k): v for k, v in params_raw.items()}
    for k, v in params_raw.items():
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise SceneError(f"parameter {k!r} must be a number, got {v!r}", where=f"{origin}: parameters.{k}")

    symbols = {c.name: c for c in coords} | {p.name: p for p in params}
    if eigenvalue is not None:  # boundary conditions may not use it: the scene refuses it there, naming the entry
        symbols[eigenvalue] = sp.Symbol(eigenvalue)
    applied = {f: sp.Function(f)(*coords) for f in fields}
    # equations, boundary values and derived quantities are expanded symbolically: fewer series terms
    expanded = MAX_EXPANDED_SERIES_TERMS
    pde_ns = Namespace(symbols=symbols, fields=applied, coordinates=coords, max_series_terms=expanded)
    bc_ns = Namespace(
        symbols=symbols | {n.name: n for n in NORMALS[: len(coords)]},
        fields=applied,
        coordinates=coords,
        max_series_terms=expanded,
    )
    exact_ns = Namespace(symbols=symbols, coordinates=coords, max_series_terms=MAX_SERIES_TERMS)
    references = _exact_eigenvalues(data.get("exact_eigenvalues"), params, origin)

    eq_texts = data["equations"]
    if not isinstance(eq_texts, list):
        raise SceneError("equations must be a list of strings", where=f"{origin}: equations")
    values = {k: exact_number(v, f"{origin}: parameters.{k}") for k, v in params.items()}
    domain_symbols = {**symbols, "_coordinates": coords, "_values": values}
    # its part names, with the other names, first
    domain = read_domain(data["domain"], f"{origin}: domain", domain_symbols, folder)
    equations = [parse_equation(t, pde_ns, where=f"{origin}: equations[{i}]") for i, t in enumerate(eq_texts)]
    boundary = _boundary(data["boundary"], bc_ns, applied, origin)
    tables = {}
    for table, what in (("exact", "exact solution"), ("guess", "initial guess")):
        raw = data.get(table, {})
        if not isinstance(raw, dict):
            raise SceneError(f"{table} must be a table field = expression", where=f"{origin}: {table}")
        tables[table] = {}
        for k, v in raw.items():
            if k not in applied:
                raise SceneError(f"{what} for unknown field {k!r}; fields are {fields}", where=f"{origin}: {table}")
            tables[table][applied[k]] = parse_expression(v, exact_ns, where=f"{origin}: {table}.{k}")
    exact = tables["exact"]
    derived = {}
    for k, v in derived_raw.items():
        derived[k] = parse_expression(v, pde_ns, where=f"{origin}: derived.{k}")
    return Scene(
        name=data["name"],
        coordinates=coords,
        fields=tuple(applied.values()),
        equations=tuple(equations),
        domain=domain,
        boundary=tuple(boundary),
        parameters=params,
        exact=exact,
        derived=derived,
        origin=origin,
        guess=tables["guess"],
        eigenvalue=None if eigenvalue is None else sp.Symbol(eigenvalue),
        exact_eigenvalues=references,
    )


def _exact_eigenvalues(raw: object, params: dict, origin: str) -> tuple[sp.Expr, ...]:
    """``exact_eigenvalues = [...]``: numbers or expressions of numbers and parameters (``"2*pi^2"``)."""
    if raw is None:
        return ()
    where = f"{origin}: exact_eigenvalues"
    if not isinstance(raw, list) or not raw:
        raise SceneError("exact_eigenvalues must be a non-empty list of numbers or expressions", where=where)
    ns = Namespace(symbols={p.name: p for p in params}, coordinates=(), max_series_terms=MAX_SERIES_TERMS)
    out = []
    for j, value in enumerate(raw):
        if isinstance(value, bool) or not isinstance(value, int | float | str):
            raise SceneError(f"expected a number or an expression, got {value!r}", where=f"{where}[{j}]")
        out.append(parse_expression(str(value), ns, where=f"{where}[{j}]"))
    return tuple(out)


def _boundary(raw: object, ns: Namespace, applied: dict, origin: str) -> list[BoundaryCondition]:
    if not isinstance(raw, list) or not raw:
        raise SceneError("boundary must be a non-empty array of [[boundary]] tables", where=f"{origin}: boundary")
    out = []
    for i, entry in enumerate(raw):
        key = f"{origin}: boundary[{i}]"
        if not isinstance(entry, dict):
            raise SceneError("each [[boundary]] entry must be a table", where=key)
        where = entry.get("where")
        parts = (where,) if isinstance(where, str) else where
        if not isinstance(parts, list | tuple) or not parts or not all(isinstance(p, str) for p in parts):
            raise SceneError("where must name a boundary part or a list of parts", where=f"{key}.where")
        kind = entry.get("kind")
        if kind == "dirichlet":
            check_boundary_keys(entry, "dirichlet", key)
            name = entry.get("field")
            if name not in applied:
                raise SceneError(
                    f"field {name!r} is not declared; fields are {list(applied)}",
                    where=f"{key}.field",
                )
            if "value" not in entry:
                raise SceneError("a dirichlet entry needs a value", where=key)
            value_ns = Namespace(symbols=ns.symbols, coordinates=ns.coordinates, max_series_terms=ns.max_series_terms)
            value = parse_expression(entry["value"], value_ns, where=f"{key}.value")
            eqs = (sp.Eq(applied[name], value, evaluate=False),)
        elif kind == "equation":
            check_boundary_keys(entry, "equation", key)
            texts = entry.get("equations")
            if not isinstance(texts, list) or not texts:
                raise SceneError("an equation entry needs a list of equations", where=f"{key}.equations")
            eqs = tuple(parse_equation(t, ns, where=f"{key}.equations[{j}]") for j, t in enumerate(texts))
        else:
            raise SceneError(
                f"unknown boundary kind {kind!r}; use 'dirichlet' or 'equation'",
                where=f"{key}.kind",
            )
        out.append(BoundaryCondition(tuple(parts), kind, eqs, str(entry.get("label", ""))))
    return out


def is_transient_file(spec: str | Path) -> bool:
    """Whether a scene file (or shipped name) has a ``[time]``, ``[initial]`` or ``[initial_rate]`` table."""
    try:
        path = resolve_scene_path(spec)
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (SceneError, OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return False  # the loader reports what is wrong with it
    return any(key in data for key in TIME_KEYS)


def load_transient_scene(spec: str | Path) -> TransientScene:
    """A transient scene from a TOML file path or a shipped scene name (a steady one is refused)."""
    scene = load_scene(spec)
    if not isinstance(scene, TransientScene):
        raise SceneError("a transient scene needs a [time] table (coordinate, start, stop)", where=scene.origin)
    return scene


def transient_from_toml(text: str, origin: str = "<toml>") -> TransientScene:
    """A transient scene from TOML text (a steady one is refused)."""
    scene = scene_from_toml(text, origin)
    if not isinstance(scene, TransientScene):
        raise SceneError("a transient scene needs a [time] table (coordinate, start, stop)", where=origin)
    return scene
