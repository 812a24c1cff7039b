"""Independent blocks of batched numpy work over a thread pool (numpy releases the GIL there)."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

T = TypeVar("T")
R = TypeVar("R")

#: Nodes per block (fits, their application, the assembly's rows): bounds the memory of the
#: dense per-node arrays at large N.
CHUNK = 20_000


def map_blocks(function: Callable[[T], R], blocks: Iterable[T]) -> list[R]:
    """``[function(b) for b in blocks]`` in block order, on up to one thread per core when there
    is more than one block; the first failing block (in order) raises. ``function`` must only
    write to its own block's part of any shared array."""
    blocks = list(blocks)
    if len(blocks) <= 1:
        return [function(b) for b in blocks]
    with ThreadPoolExecutor(min(len(blocks), os.cpu_count() or 1)) as pool:
        return list(pool.map(function, blocks))
