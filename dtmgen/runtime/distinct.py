"""Distinct rows of an integer key matrix, by hashing: the sharing behind the pattern operators
(one fit per distinct neighbour pattern) and DTM-II's shared two-hop rows."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

_MIX_SEED = 0

#: Neighbour offsets (over h) are compared as integers of this many units of h: equal to 2^-40 is
#: the same pattern (local._distinct_patterns, and the mirror images of runtime/symmetry.py).
QUANTUM = 2.0**40


@lru_cache(maxsize=64)
def _mix(width: int) -> np.ndarray:
    """The odd 64-bit multipliers that hash a row of ``width`` words (the same for every call:
    drawn once per width, not by a new generator each call)."""
    mix = np.random.default_rng(_MIX_SEED).integers(1, 2**63, size=width, dtype=np.uint64) | np.uint64(1)
    mix.flags.writeable = False
    return mix


def distinct_rows(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One row index per distinct row of ``keys (n, k)`` (int64) and each row's distinct number,
    ``keys[first][inverse] == keys``. Rows are hashed to one integer each and the hashes made
    unique; a collision (rows that differ under one hash) is detected and falls back to
    comparing whole rows."""
    keys = np.ascontiguousarray(keys, dtype=np.int64)
    words = keys.reshape(len(keys), -1).view(np.uint64)
    mix = _mix(words.shape[1])
    with np.errstate(over="ignore"):
        hashed = words @ mix  # wraps modulo 2^64
    _, first, inverse = np.unique(hashed, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    # a collision can only hide in a hash that several rows share: only those rows are compared
    # (none on scattered nodes, whose rows all hash apart)
    shared = np.flatnonzero(np.bincount(inverse, minlength=len(first))[inverse] > 1)
    if len(shared) == len(keys):
        collided = not np.array_equal(keys[first][inverse], keys)
    else:
        collided = len(shared) > 0 and not np.array_equal(keys[first[inverse[shared]]], keys[shared])
    if collided:
        rows = words.view(np.dtype((np.void, words.dtype.itemsize * words.shape[1]))).ravel()
        _, first, inverse = np.unique(rows, return_index=True, return_inverse=True)
        inverse = inverse.ravel()
    return first, inverse
