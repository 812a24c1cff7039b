"""The library front door: scene -> transform -> expansion -> generated module."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType

from .codegen import (
    DamagedModuleError,
    GeneratedModule,
    default_cache_dir,
    load_module,
    render,
    write_atomic,
)
from .expansion import LocalExpansion, expand
from .scene import Scene, load_scene
from .transform import transform


def as_scene(scene: Scene | str | Path) -> Scene:
    return scene if isinstance(scene, Scene) else load_scene(scene)


def local_expansion(
    scene: Scene | str | Path, order: int, terms: int | None = None, family: str = "dtm"
) -> LocalExpansion:
    """The reduced (``dtm``) or full (``ssph``) local expansion of a scene."""
    return expand(transform(as_scene(scene), numeric=True), order, terms, family)


def generate(scene: Scene | str | Path, order: int, terms: int | None = None, family: str = "dtm") -> GeneratedModule:
    """Render the module text for a scene (nothing is written)."""
    return render(local_expansion(scene, order, terms, family))


def write_module(generated: GeneratedModule, out_dir: Path) -> Path:
    """Write a generated module atomically into ``out_dir``; returns its path."""
    path = Path(out_dir) / generated.filename
    write_atomic(path, generated.text)
    return path


def cached_module(
    scene: Scene | str | Path,
    order: int,
    terms: int | None = None,
    family: str = "dtm",
    cache_dir: Path | None = None,
) -> ModuleType:
    """Import the generated module for these options, generating it once per cache key.

    The key hashes the normalised scene, the options, the template text and the dtmgen
    version; an entry whose checksum fails is regenerated, never imported.
    """
    generated = generate(scene, order, terms, family)
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path = folder / f"{Path(generated.filename).stem}_{generated.key[:16]}.py"
    if path.exists():
        try:
            return load_module(path)
        except DamagedModuleError:
            pass
    write_atomic(path, generated.text)
    return load_module(path)
