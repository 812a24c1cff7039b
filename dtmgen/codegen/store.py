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


class UnsafeCacheError(RuntimeError):
    """A cache folder others may write into: its modules are imported and run, so it is refused."""


def _process_umask() -> int:
    """The process's umask (read by setting and restoring it, once, at import)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _process_umask()
#: Temporaries of an interrupted write older than this many seconds are removed from the cache.
STALE_SECONDS = 3600.0


def default_cache_dir() -> Path:
    """``$DTMGEN_CACHE``, else ``$XDG_CACHE_HOME/dtmgen``, else ``~/.cache/dtmgen``."""
    if os.environ.get("DTMGEN_CACHE"):
        return Path(os.environ["DTMGEN_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "dtmgen"


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and ``os.replace``; the file gets the
    permissions the user's umask gives a new file (``tempfile`` makes it owner-only)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)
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


def private_cache_dir(folder: Path) -> Path:
    """``folder``, created owner-only (0700) if it does not exist, refused if others may write into
    it (a module found there is imported and run), with the temporaries of interrupted writes
    older than :data:`STALE_SECONDS` removed."""
    folder = Path(folder)
    if not folder.exists():
        folder.mkdir(parents=True, mode=0o700, exist_ok=True)
    mode = folder.stat().st_mode
    if os.name == "posix" and mode & 0o022:
        raise UnsafeCacheError(
            f"the cache folder {folder} is writable by others (mode {oct(mode & 0o777)}); dtmgen imports and runs "
            f"the modules it finds there, so it refuses it: chmod go-w {folder}, or set DTMGEN_CACHE to a "
            "folder of your own"
        )
    _remove_stale_temporaries(folder)
    return folder


_SWEPT: set[Path] = set()


def _remove_stale_temporaries(folder: Path) -> None:
    """Remove ``.*.tmp`` files older than :data:`STALE_SECONDS` (a killed write), once per folder
    and process; younger ones may be another process's write in progress."""
    if folder in _SWEPT:
        return
    _SWEPT.add(folder)
    import time

    now = time.time()
    for stale in folder.glob(".*.tmp"):
        try:
            if now - stale.stat().st_mtime > STALE_SECONDS:
                stale.unlink()
        except OSError:
            pass
