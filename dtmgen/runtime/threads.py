"""Independent blocks of batched numpy work over a thread pool (numpy releases the GIL there)."""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor, wait
from typing import TypeVar

T = TypeVar("T")
R = TypeVar("R")

#: Nodes per block (fits, their application, the assembly's rows): bounds the memory of the
#: dense per-node arrays at large N.
CHUNK = 20_000

_PREFIX = "dtmgen-block"
_lock = threading.Lock()
_pool: tuple[int, ThreadPoolExecutor] | None = None  # (the process that made it, the pool)


def _shared_pool() -> ThreadPoolExecutor:
    """One pool of one thread per core for the process, made on first use (starting threads for
    every call cost 0.3-0.4 ms a call here, against 0.03-0.06 ms to reuse them) and made anew in
    a forked child, where the parent's threads do not exist."""
    global _pool
    with _lock:
        if _pool is None or _pool[0] != os.getpid():
            _pool = (os.getpid(), ThreadPoolExecutor(os.cpu_count() or 1, thread_name_prefix=_PREFIX))
        return _pool[1]


def map_blocks(function: Callable[[T], R], blocks: Iterable[T]) -> list[R]:
    """``[function(b) for b in blocks]`` in block order, on up to one thread per core when there
    is more than one block; every block finishes before the first failing one (in order) raises.
    ``function`` must only write to its own block's part of any shared array. Called from a
    block itself, it runs serially (a nested wait on a full pool would never end)."""
    blocks = list(blocks)
    if len(blocks) <= 1 or threading.current_thread().name.startswith(_PREFIX):
        return [function(b) for b in blocks]
    pool = _shared_pool()
    futures = [pool.submit(function, b) for b in blocks]
    wait(futures)
    return [f.result() for f in futures]
