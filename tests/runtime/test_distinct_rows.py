"""distinct_rows (runtime/distinct.py): rows grouped by one 64-bit hash each, collisions caught
by comparing the rows that share a hash."""

import numpy as np

from dtmgen.runtime import distinct
from dtmgen.runtime.distinct import distinct_rows


def _mix(columns: int) -> np.ndarray:
    """The hash's multipliers, as distinct_rows draws them."""
    rng = np.random.default_rng(distinct._MIX_SEED)
    return rng.integers(1, 2**63, size=columns, dtype=np.uint64) | np.uint64(1)


def _check(keys: np.ndarray, groups: int) -> None:
    first, inverse = distinct_rows(keys)
    assert len(first) == groups
    assert np.array_equal(keys[first][inverse], keys)
    for a in range(len(keys)):  # equal rows, and only they, share a number
        assert np.array_equal(inverse == inverse[a], (keys == keys[a]).all(axis=1))


def test_rows_that_all_differ_are_each_their_own_group():
    keys = np.random.default_rng(0).integers(-(2**40), 2**40, size=(200, 6))
    first, inverse = distinct_rows(keys)
    assert np.array_equal(np.sort(first), np.arange(200)) and np.array_equal(first[inverse], np.arange(200))


def test_a_hash_collision_is_caught_with_and_without_repeated_rows():
    """Two different rows of one hash (``(x + m1, y - m0)`` hashes as ``(x, y)`` modulo 2^64):
    among rows that otherwise all differ, and among rows that repeat."""
    m0, m1 = (int(v) for v in _mix(2))
    x, y = 12345, 678
    other = ((x + m1) % 2**64, (y - m0) % 2**64)
    colliding = np.array([[x, y], other], dtype=np.uint64).view(np.int64)
    rest = np.random.default_rng(1).integers(0, 2**40, size=(20, 2))
    _check(np.concatenate([rest, colliding]), 22)
    _check(np.concatenate([rest, colliding, rest[:5], colliding[:1]]), 22)


def test_repeated_rows_share_their_number():
    rng = np.random.default_rng(2)
    base = rng.integers(0, 50, size=(7, 4))
    picks = rng.integers(0, 7, size=60)
    _check(base[picks], len(np.unique(base[picks], axis=0)))


def test_distinct_patterns_take_the_probe_only_where_it_tells_every_node_apart():
    from dtmgen.runtime import local
    from dtmgen.runtime.local import _distinct_patterns

    rng = np.random.default_rng(3)
    n, m = 40, 9
    offsets = rng.uniform(-2, 2, size=(n, m, 2))
    offsets[:, 0] = 0.0
    mask = np.ones((n, m), dtype=bool)
    mask[::3, -2:] = False  # padded supports
    first, inverse = _distinct_patterns(offsets, mask)  # scattered: every node its own, in node order
    assert np.array_equal(first, np.arange(n)) and np.array_equal(inverse, np.arange(n))
    # nodes alike in the probed neighbours but not beyond them, and nodes alike throughout
    same = offsets.copy()
    same[1, : local.PROBE_SLOTS + 1] = same[0, : local.PROBE_SLOTS + 1]  # differs past the probe
    same[2] = same[0]  # the same pattern as node 0
    mask[1:3] = mask[0]
    first, inverse = _distinct_patterns(same, mask)
    assert len(first) == n - 1 and inverse[2] == inverse[0] and inverse[1] != inverse[0]
    assert np.array_equal(first, distinct_rows(local._quantised(same, mask).reshape(n, -1))[0])
