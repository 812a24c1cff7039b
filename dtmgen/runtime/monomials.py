"""The monomials of a local Taylor expansion and their derivatives at offsets from nodes.

A node's local expansion is ``u(x) = sum_e c_e (x - x_i)^e`` over the exponents ``e`` of a
generated module's ``EXPONENTS`` (graded order, Eq. 4.19); every fit, row and check of the
runtime evaluates those monomials, or a derivative of them, at the offsets ``x - x_i`` of a
node's neighbours. The exponents are all a module contributes: the algorithm is the same for
every scene, so it lives here once.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np


def monomials(exponents: np.ndarray, offsets: np.ndarray, derivative: tuple[int, ...] | None = None) -> np.ndarray:
    """The ``derivative`` of every monomial ``(x - x_i)^e`` of ``exponents (n_e, dim)`` at ``offsets``.

    ``offsets`` are positions relative to the node, ``(..., dim)``; ``derivative`` is a
    multi-index (default: the values, ``(0, ..., 0)``). The result is ``offsets.shape[:-1] +
    (n_e,)``: ``d^k/dx^k (x - x_i)^e = e! / (e - k)! (x - x_i)^(e - k)``, per axis.

    One plane per monomial (a view: the monomial axis is last, the planes contiguous), built by
    one operation per axis over all offsets: each axis's powers come by repeated products, its
    factor of each power (``power! / (power - k)! offset^(power - k)``) is formed once and then
    written into, or multiplied in place into, every plane with that power (never a gathered copy).
    """
    exponents = np.asarray(exponents, dtype=np.int64)
    offsets = np.asarray(offsets, dtype=float)
    dim = exponents.shape[1]
    if offsets.shape[-1:] != (dim,):
        raise ValueError(f"offsets must end with the {dim} coordinates of the exponents, got shape {offsets.shape}")
    derivative = (0,) * dim if derivative is None else tuple(int(k) for k in derivative)
    if len(derivative) != dim:
        raise ValueError(f"derivative {derivative} must have one order per coordinate ({dim})")
    out = np.empty((len(exponents),) + offsets.shape[:-1])  # one plane per monomial
    groups = _planes_of_each_power(exponents.tobytes(), exponents.shape)
    for axis, (count, powers) in enumerate(zip(derivative, groups, strict=True)):
        offset = offsets[..., axis]
        table = [None, offset]  # offset**k by repeated products, as far as the powers need
        while len(table) <= powers[-1][0] - count:
            table.append(table[-1] * offset)
        for power, planes in powers:  # this axis's factor of each power, once, for its planes
            if power < count:  # differentiated more often than the power: zero (never inf * 0)
                for e in planes:
                    out[e, ...] = 0.0
                continue
            if count:
                factor = float(np.prod(np.arange(power - count + 1, power + 1)))  # power! / (power - count)!
                factor = factor if power == count else table[power - count] * factor
            elif power:
                factor = table[power]
            elif axis == 0:  # the power 0 undifferentiated: one
                factor = 1.0
            else:
                continue
            for e in planes:
                if axis == 0:
                    out[e, ...] = factor
                else:
                    out[e, ...] *= factor
    return np.moveaxis(out, 0, -1)


@lru_cache(maxsize=256)
def _planes_of_each_power(
    exponents: bytes, shape: tuple[int, int]
) -> tuple[tuple[tuple[int, tuple[int, ...]], ...], ...]:
    """Per axis, each power that occurs (ascending) with the monomials that have it."""
    exponents = np.frombuffer(exponents, dtype=np.int64).reshape(shape)
    return tuple(
        tuple((int(p), tuple(int(e) for e in np.flatnonzero(column == p))) for p in np.unique(column))
        for column in exponents.T
    )
