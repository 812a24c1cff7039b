"""Multi-indices: the graded order of Taylor coefficients, boxes and splittings."""

from __future__ import annotations

import itertools
from collections.abc import Iterator


def exponents_of_degree(dimension: int, degree: int) -> list[tuple[int, ...]]:
    """Exponents of total ``degree`` in the thesis's order (Eq. 3.3-3.4, 4.19, 4.45).

    Pure powers first, along the axes in order (``x^n, y^n, z^n``), then mixed exponents
    with fewer non-zero entries first, each group in descending lexicographic order. In 2D
    this gives ``(2,0), (0,2), (1,1)`` as Eq. 4.19; in 3D the thesis's Eq. 3.3 lists the
    mixed second-order terms cyclically (xy, yz, xz) where this order gives xy, xz, yz.
    """
    if degree == 0:
        return [(0,) * dimension]
    pure = [tuple(degree if d == axis else 0 for d in range(dimension)) for axis in range(dimension)]
    mixed = [e for e in itertools.product(range(degree + 1), repeat=dimension) if sum(e) == degree and e not in pure]
    mixed.sort(key=lambda e: (sum(1 for a in e if a), tuple(-a for a in e)))
    return pure + mixed


def graded_exponents(dimension: int, order: int) -> list[tuple[int, ...]]:
    """All exponents of total degree ``<= order`` in graded order."""
    return [e for degree in range(order + 1) for e in exponents_of_degree(dimension, degree)]


def box(index: tuple[int, ...]) -> Iterator[tuple[int, ...]]:
    """All multi-indices ``r <= index`` componentwise."""
    return itertools.product(*(range(i + 1) for i in index))


def splits(total: tuple[int, ...], parts: int) -> Iterator[tuple[tuple[int, ...], ...]]:
    """All ways to write ``total`` as an ordered sum of ``parts`` multi-indices."""
    if parts == 1:
        yield (total,)
        return
    for first in box(total):
        rest = tuple(t - f for t, f in zip(total, first, strict=True))
        for tail in splits(rest, parts - 1):
            yield (first, *tail)
