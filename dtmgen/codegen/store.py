"""Writing and loading generated modules: atomic writes, a verified cache.

Writes go to a temporary file in the target folder and are renamed into place, so a killed
run or two concurrent generators never leave a partial module. A module is imported only
when its checksum line matches its text; a damaged cache entry is regenerated instead.
"""

from __future__ import annotations

import importlib.util
import os
import tempfile
from pathlib import Path
from types import ModuleType

from .seal import is_intact


class DamagedModuleError(RuntimeError):
    """A generated module whose checksum does not match (truncated or edited)."""


def default_cache_dir() -> Path:
    """``$DTMGEN_CACHE``, else ``$XDG_CACHE_HOME/dtmgen``, else ``~/.cache/dtmgen``."""
    if os.environ.get("DTMGEN_CACHE"):
        return Path(os.environ["DTMGEN_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "dtmgen"


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and ``os.replace``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def load_module(path: Path) -> ModuleType:
    """Import a generated module after checking its checksum."""
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    if not is_intact(text):
        raise DamagedModuleError(f"{path}: checksum does not match; regenerate the module")
    name = f"dtmgen_generated_{path.stem}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise DamagedModuleError(f"{path}: cannot be imported")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
