"""A scene as a solve reads it, from the cache, without SymPy: the compiled scene module
(:mod:`.scene_module`) and the domain rebuilt from the scene file's table.

Two cache entries per scene file make a second ``dtmgen solve`` of it free of symbolic work:

* ``NAME_scene_KEY.py``, the scene's compiled module (names, orders, the conditions in force on
  each part, the exact solution and the Dirichlet data as numpy functions), keyed like a generated
  module by the normalised scene (:func:`.scene_module.scene_module_key`); every solve of a scene
  takes its data functions from it (:func:`scene_data`), so they are printed once per scene, not
  compiled by ``lambdify`` in every process;
* ``scene_file_KEY.link``, keyed by the file's bytes, the dtmgen version, the generator's source
  fingerprint and the template (:func:`file_key`), naming that module: what maps a file to its
  normalised scene's key without parsing it.

:func:`load_compiled` is the command line's way in: where the file's link and module are in the
cache (and intact, and trusted: :mod:`.store`) it gives a :class:`CompiledScene`; otherwise it
loads the scene with SymPy and writes both entries where the scene qualifies (a steady scene, not
an eigenproblem, whose domain rebuilds without SymPy: :data:`~dtmgen.scene.loader.TABLE_KINDS`).
The generated modules for the solve's orders are found by the scene hash the compiled module
carries (:func:`.hashing.scene_hash`).

A :class:`CompiledScene` answers what the runtime asks of a scene on a solve (name, dimension,
fields, orders, conditions per part, domain); anything symbolic (its equations, its expressions)
it takes from the full :class:`~dtmgen.scene.Scene`, loaded with SymPy on first use.
"""

from __future__ import annotations

import hashlib
import re
import tomllib
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

from .._version import __version__
from ..outputs.atomic import write_atomic
from ..scene.errors import SceneError
from ..scene.files import domain_from_table, rebuildable, resolve_scene_path
from .hashing import generator_fingerprint
from .seal import seal, verified_checksum
from .store import DamagedModuleError, check_trusted_file, default_cache_dir, load_cached_module, private_cache_dir
from .template import template_text

if TYPE_CHECKING:
    from ..scene.model import Scene

SCENE_TEMPLATE = "scene.py.j2"


@dataclass(frozen=True)
class BoundaryEntry:
    """One ``[[boundary]]`` entry of a compiled scene: its parts, kind and label, and its place in
    the scene's list (what node classification ranks by); its equations come from the full scene."""

    parts: tuple[str, ...]
    kind: str
    label: str
    index: int
    scene: CompiledScene = field(compare=False, repr=False)

    @property
    def equations(self):
        return self.scene.full.boundary[self.index].equations

    def fields(self, scene_fields) -> frozenset[int]:
        return self.scene.full.boundary[self.index].fields(scene_fields)


class CompiledScene:
    """A validated steady scene as the cache holds it (module docstring). ``full`` is the
    :class:`~dtmgen.scene.Scene` itself (loaded with SymPy on first use); attributes this class
    does not hold (``equations``, ``fields``, ``exact``, ...) are the full scene's."""

    def __init__(self, module: ModuleType, path: Path, table: dict):
        self.module = module
        self.path = Path(path)
        self.origin = self.path.name
        self.name: str = module.SCENE
        self.scene_hash: str = module.SCENE_HASH
        self.coordinate_names: tuple[str, ...] = tuple(module.COORDINATES)
        self.field_names: tuple[str, ...] = tuple(module.FIELDS)
        self.field_orders: tuple[int, ...] = tuple(module.FIELD_ORDERS)
        self.conditions_needed: tuple[int, ...] = tuple(module.CONDITIONS_NEEDED)
        self.eigenvalue = None  # an eigenproblem is never compiled
        self.derived_names: tuple[str, ...] = tuple(table.get("derived", {}))  # their expressions: the full scene's
        self.domain = domain_from_table(table["domain"], f"{self.origin}: domain")
        self.boundary = tuple(
            BoundaryEntry(tuple(parts), kind, label, i, self) for i, (parts, kind, label) in enumerate(module.BOUNDARY)
        )

    @property
    def dimension(self) -> int:
        return len(self.coordinate_names)

    def conditions_on(self, part: str) -> tuple[BoundaryEntry, ...]:
        """The entries in force on ``part`` (as :meth:`dtmgen.scene.Scene.conditions_on` chose them)."""
        return tuple(self.boundary[i] for i in self.module.CONDITIONS[part])

    @cached_property
    def full(self) -> Scene:
        """The scene itself, loaded from its file (SymPy)."""
        from ..scene.loader import load_scene
        from .hashing import scene_hash

        scene = load_scene(self.path)
        if scene_hash(scene) != self.scene_hash:
            raise SceneError(f"the scene file {self.path} changed while it was being solved; run again")
        return scene

    def __getattr__(self, name: str):
        if name.startswith("__") or "path" not in self.__dict__:
            raise AttributeError(name)
        return getattr(self.full, name)

    def __repr__(self) -> str:
        return f"CompiledScene({self.name!r}, from {self.origin})"


def file_key(data: bytes) -> str:
    """The key of a scene file's bytes: with the version, the generator's source fingerprint (the
    loader's meaning of the file) and the compiled module's template."""
    digest = hashlib.sha256(b"dtmgen scene file\n")
    for part in (__version__, generator_fingerprint(), template_text(SCENE_TEMPLATE)):
        digest.update(part.encode() + b"\n")
    digest.update(data)
    return digest.hexdigest()


_LINK_TARGET = re.compile(r"[a-z][a-z0-9_]*_scene_[0-9a-f]{16}\.py\Z")
_COMPILED: dict[Path, tuple[bytes, CompiledScene]] = {}  # path -> (its bytes, the compiled scene)


def load_compiled(spec: str | Path):
    """A scene file or shipped scene's name as a :class:`CompiledScene` where the cache holds it,
    else the scene loaded with SymPy (a :class:`~dtmgen.scene.Scene` or a transient scene), its
    compiled entries written where it qualifies (module docstring)."""
    path = resolve_scene_path(spec)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SceneError(f"cannot read scene file: {exc}", where=str(path)) from None
    known = _COMPILED.get(path.resolve())
    if known is not None and known[0] == data:
        return known[1]
    folder = private_cache_dir(default_cache_dir())
    link = folder / f"scene_file_{file_key(data)[:16]}.link"
    compiled = _from_link(link, path, data)
    if compiled is not None:
        _COMPILED[path.resolve()] = (data, compiled)
        return compiled
    from ..scene.loader import load_scene

    scene = load_scene(path)
    table = _table(data)
    if _qualifies(scene, table):
        entry = _scene_module_path(scene, folder)
        write_atomic(link, seal(entry.name + "\n"), private=True)
    return scene


def _table(data: bytes) -> dict | None:
    try:
        return tomllib.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None


def _qualifies(scene, table: dict | None) -> bool:
    from ..scene.model import Scene

    return type(scene) is Scene and scene.eigenvalue is None and table is not None and rebuildable(table.get("domain"))


def _from_link(link: Path, path: Path, data: bytes) -> CompiledScene | None:
    """The compiled scene a link names, or None where there is no link, or it or its module is
    damaged or missing (they are written again); a link or module others could have put there is
    refused (:class:`~dtmgen.codegen.store.UnsafeCacheError`)."""
    if not link.exists() and not link.is_symlink():
        return None
    check_trusted_file(link)
    text = link.read_text(encoding="utf-8")
    target = text.split("\n", 1)[0]
    if verified_checksum(text) is None or not _LINK_TARGET.match(target):
        return None
    module_path = link.parent / target
    if not module_path.exists() and not module_path.is_symlink():
        return None
    try:
        module = load_cached_module(module_path)
    except DamagedModuleError:
        return None
    table = _table(data)
    if table is None or not rebuildable(table.get("domain")):
        return None
    return CompiledScene(module, path, table)


# -- the data functions of any scene -------------------------------------------------------------
_MODULES: dict[tuple[Path, str], ModuleType] = {}  # (cache folder, module key) -> the compiled module


def scene_module(scene) -> ModuleType:
    """The compiled module of a scene (a :class:`CompiledScene`'s own; for a
    :class:`~dtmgen.scene.Scene`, from the cache, rendered and written once per scene)."""
    if isinstance(scene, CompiledScene):
        return scene.module
    from .scene_module import scene_module_key

    folder, key = default_cache_dir(), scene_module_key(scene)
    module = _MODULES.get((folder, key))  # loaded (and checked) before in this process: nothing read again
    if module is None:
        folder = private_cache_dir(folder)
        module = _MODULES[(folder, key)] = load_cached_module(_scene_module_path(scene, folder))
    return module


def _scene_module_path(scene: Scene, folder: Path) -> Path:
    """Where the scene's compiled module is, written there if it is not (or is damaged)."""
    from .scene_module import render_scene, scene_module_filename, scene_module_key

    path = folder / scene_module_filename(scene.name, scene_module_key(scene))
    if path.exists() or path.is_symlink():
        check_trusted_file(path)
        if verified_checksum(path.read_text(encoding="utf-8")) is not None:
            return path
    write_atomic(path, render_scene(scene), private=True)
    return path


def exact_function(scene):
    """The exact solution as a numpy function of the coordinates (one value per field), or None
    where the scene has none (or one numpy cannot print)."""
    return scene_module(scene).exact


def dirichlet_functions(scene, part: str) -> tuple:
    """``(field, function)`` of each Dirichlet condition in force on ``part`` (function None where
    numpy cannot print the value)."""
    return scene_module(scene).DIRICHLET[part]


def evaluate(function, points: np.ndarray) -> np.ndarray:
    """A data function of the coordinates at ``points (N, dim)``, shape ``(N,)`` (a constant broadcast)."""
    with np.errstate(all="ignore"):
        return np.broadcast_to(np.asarray(function(*points.T), dtype=float), (len(points),))
