"""Mirror-image neighbour patterns share one least-squares fit: the signed permutations of the axes.

On a uniform grid the node near the left edge sees the mirror image of what the node near the right
edge sees, the node near the bottom edge (equal steps) the axis-swapped image of the node near the
left edge. Such patterns are related by an element ``S`` of the group of signed permutations of the
axes, ``(S x)_i = s_i x_{p(i)}`` (2 elements in 1D, 8 in 2D, 48 in 3D). Where the local basis and
the kernel are invariant under ``S``, the fit of one pattern gives the other's exactly, with no
factorisation: the distinct patterns of a block (:func:`~dtmgen.runtime.local._distinct_patterns`)
are grouped into classes under the admissible elements, one canonical image per class is fitted and
its operators are mapped to every member.

The maths, for the weighted least-squares fits (SSPH, Eq. 3.5-3.10, and DTM-IV, §4.3.3):

* Monomials. ``(S x)^e' = sigma_e' x^tau(e')``: the full monomial vector transforms as
  ``M(S x) = M(x) Sigma_S``, a signed permutation of the exponents (``tau(e')_{p(i)} = e'_i``,
  ``sigma_e' = prod_i s_i^e'_i``), provided the exponent set is closed under ``p``.
* Basis. The reduced basis of a generated module is ``phi_f(x) = M(x) R_f`` per field ``f``
  (Eq. 5.12; SSPH: ``R = I``), so ``phi(S x) = phi(x) T_S`` holds iff ``Sigma_S R_f = R_f T_S`` for
  every field with one ``T_S``. With the free coefficients' own rows of ``R`` the identity,
  ``T_S`` is those rows of ``Sigma_S R``; ``S`` is admissible only where that ``T_S`` is a signed
  permutation (so the designs' condition numbers are equal) and ``Sigma_S R = R T_S`` holds to
  the basis's rounding (:data:`TOLERANCE`). The PDE's relations decide: an advection term
  ``u_x`` breaks ``x -> -x``, anisotropic coefficients break ``x <-> y``; the admissible
  elements form a subgroup.
* Kernel. ``W(S x) = W(x)`` for every radial kernel (:class:`~dtmgen.runtime.kernels.Kernel`);
  anything else is not shared.
* Operators. If a member's offsets are ``X'_j = S X_{pi(j)}`` (``pi``: the neighbour permutation),
  its weighted design is the representative's with rows permuted and columns multiplied by
  ``T_S``, so ``H' = T_S^-1 H Pi`` and the known-part products ``G = sum_j H_j M(X_j)`` become
  ``G' = T_S^-1 G Sigma_S``: with ``T_S e_k = s_k e_{t(k)}``, ``H'[k, j, f] = s_k H[t(k), pi(j), f]``
  and ``G'[k, f, e'] = s_k sigma_e' G[t(k), f, tau(e')]``. Only signs and indices move: the mapped
  operators equal a direct fit at the member's offsets to its rounding (about ``eps cond``).

Classes are found from the quantised offsets (2^-40 of ``h``, as the distinct patterns): every
pattern's neighbour set is hashed (an order-free sum of one hash per offset) under each admissible
element, a pattern's canonical image is its image of least hash, patterns with the same least
hash form a class, and each member's neighbour permutation is found and checked exactly on the
integer offsets (a pattern whose check fails is a class of its own). The canonical image (with its
neighbours in the order of their hashes) is what is fitted. On a tensor grid it is snapped to the
lattice and a class is fitted once for all blocks (:class:`SharedClasses`), so a pattern's operator
does not depend on the block it falls in; off a grid only patterns whose invariants another
pattern shares are classified (:func:`pattern_classes`). Node-dependent bases, a varying spacing,
scattered nodes and the moment methods (DTM-I-III, whose test functions ``D^b W`` would transform
too) keep the fits of every distinct pattern (docs/methods.md, "Mirror-image patterns").
"""

from __future__ import annotations

import itertools
import threading
from concurrent.futures import Future
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np

from .distinct import QUANTUM, distinct_rows
from .kernels import Kernel

#: How far (relative to the basis's largest entry) ``Sigma_S R`` and ``R T_S`` may differ: the
#: scaled basis's entries carry the rounding of ``h^degree`` over ``h^degree``; a relation the
#: symmetry breaks changes them by a coefficient of the PDE, many orders more.
TOLERANCE = 64 * np.finfo(float).eps
#: Off a lattice, the classes are used only where they spare at least one fit in this many.
SAVING = 8
#: Entries (per element) of the classification's temporaries at once: elements are taken a few at a time.
CLASS_ENTRIES = 2**21
#: Entries per batch of the operators' mapping (bounds its index temporaries: 8 MB).
MAP_ENTRIES = 2**20


@dataclass(frozen=True)
class Symmetries:
    """The admissible signed permutations of a basis (identity first): ``perm (g, dim)`` and
    ``signs (g, dim)`` with ``(S x)_i = signs_i x_{perm_i}``; their actions on the monomials
    (``M(S x)_e = mono_sign[e] M(x)_{mono_perm[e]}``) and on the free coefficients
    (``phi(S x)_k = free_sign[k] phi(x)_{free_perm[k]}``), and ``compose[a, b]``, the index of
    ``S_a^-1 S_b``."""

    perm: np.ndarray
    signs: np.ndarray
    mono_perm: np.ndarray  # (g, n_e)
    mono_sign: np.ndarray  # (g, n_e)
    free_perm: np.ndarray  # (g, n_free)
    free_sign: np.ndarray  # (g, n_free)
    compose: np.ndarray  # (g, g)
    free_negative: np.ndarray = field(init=False, repr=False)  # (g, n_free): free_sign < 0, as 0/1
    mono_negative: np.ndarray = field(init=False, repr=False)  # (g, n_e): mono_sign < 0, as 0/1

    @property
    def count(self) -> int:
        return len(self.perm)

    def __post_init__(self) -> None:  # the signs' negatives as 0/1, for the maps' gathers
        object.__setattr__(self, "free_negative", (self.free_sign < 0).astype(np.int64))
        object.__setattr__(self, "mono_negative", (self.mono_sign < 0).astype(np.int64))


def signed_permutations(dim: int) -> tuple[np.ndarray, np.ndarray]:
    """All ``2^dim dim!`` signed permutations of ``dim`` axes, ``perm`` and ``signs`` ``(g, dim)``,
    the identity first."""
    perms = list(itertools.permutations(range(dim)))
    signs = list(itertools.product((1, -1), repeat=dim))
    pairs = [(p, s) for p in perms for s in signs]
    return np.array([p for p, _ in pairs], dtype=np.int64), np.array([s for _, s in pairs], dtype=np.int64)


def _matrices(perm: np.ndarray, signs: np.ndarray) -> np.ndarray:
    """``(g, dim, dim)`` matrices of the signed permutations: ``S[i, perm[i]] = signs[i]``."""
    g, dim = perm.shape
    out = np.zeros((g, dim, dim), dtype=np.int64)
    out[np.arange(g)[:, None], np.arange(dim)[None, :], perm] = signs
    return out


def basis_symmetries(basis, kernel) -> Symmetries | None:
    """The signed permutations under which ``basis`` (a
    :class:`~dtmgen.runtime.local.ScaledBasis`) and ``kernel`` are invariant (module docstring),
    or None where only the identity is (or the basis depends on the node, or the kernel is not a
    radial :class:`~dtmgen.runtime.kernels.Kernel`)."""
    if basis.per_node or not radial(kernel):
        return None
    red = np.ascontiguousarray(basis.reduction, dtype=float)
    exps = np.ascontiguousarray(basis.exponents, dtype=np.int64)
    free = tuple((int(f), tuple(int(v) for v in e)) for f, e in basis.free)
    return _symmetries(exps.tobytes(), exps.shape, red.tobytes(), red.shape, free)


def radial(kernel) -> bool:
    """Whether a kernel (through its timing wrappers) is one of the radial kernels."""
    while not isinstance(kernel, Kernel):
        if type(kernel).__name__ == "ScaledKernel" or not hasattr(kernel, "kernel"):
            return False  # a kernel in each node's own units (a varying spacing), or an unknown callable
        kernel = kernel.kernel
    return True


@lru_cache(maxsize=64)
def _symmetries(exps_bytes, exps_shape, red_bytes, red_shape, free) -> Symmetries | None:
    exps = np.frombuffer(exps_bytes, dtype=np.int64).reshape(exps_shape)
    red = np.frombuffer(red_bytes, dtype=float).reshape(red_shape)  # (F, n_e, n_free)
    fields, n_e, n_free = red.shape
    dim = exps.shape[1]
    where = {tuple(e): i for i, e in enumerate(exps.tolist())}
    try:
        free_rows = np.array([f * n_e + where[e] for f, e in free])
    except KeyError:
        return None
    flat = red.reshape(fields * n_e, n_free)
    # the scaled basis carries the rounding of h^degree / h^degree: equal to a few units in the last place
    tol = TOLERANCE * max(1.0, float(np.abs(red).max()))
    if not np.allclose(flat[free_rows], np.eye(n_free), rtol=0, atol=tol):
        return None  # a basis not parametrised by its free coefficients: no T_S from its rows
    perm, signs = signed_permutations(dim)
    kept = []
    for p, s in zip(perm, signs, strict=True):
        # M(Sx)_e' = sigma_e' M(x)_tau(e'), tau(e')[p[i]] = e'[i]
        image = np.zeros_like(exps)
        image[:, p] = exps
        try:
            tau = np.array([where[tuple(e)] for e in image.tolist()])
        except KeyError:
            continue  # the exponent set is not closed under this permutation
        sigma = np.prod(np.where(s[None, :] < 0, (-1) ** (exps % 2), 1), axis=1)
        # (Sigma R)[tau(e')] = sigma_e' R[e'], per field
        mapped = np.empty_like(red)
        mapped[:, tau, :] = sigma[None, :, None] * red
        T = mapped.reshape(fields * n_e, n_free)[free_rows]  # (n_free, n_free): T[l, k]
        signed = np.round(T)
        nonzero = signed != 0
        if not (
            np.allclose(T, signed, rtol=0, atol=tol)
            and np.all(nonzero.sum(axis=0) == 1)
            and np.all(nonzero.sum(axis=1) == 1)
            and np.all(np.abs(signed[nonzero]) == 1)
        ):
            continue  # T_S is not a signed permutation
        t = np.argmax(nonzero, axis=0)  # phi(Sx)_k = s_k phi(x)_t(k)
        sk = signed[t, np.arange(n_free)]
        if not np.allclose(mapped, red[:, :, t] * sk[None, None, :], rtol=0, atol=tol):  # Sigma R = R T
            continue
        kept.append((p, s, tau, sigma, t, sk.astype(np.int64)))
    if len(kept) <= 1:
        return None
    p, s, tau, sigma, t, sk = (np.array(column) for column in zip(*kept, strict=True))
    mats = _matrices(p, s)
    keys = {m.tobytes(): i for i, m in enumerate(mats)}
    compose = np.array([[keys.get((a.T @ b).tobytes(), -1) for b in mats] for a in mats])
    if np.any(compose < 0):  # closed by construction (module docstring); a safeguard
        return None
    return Symmetries(p, s, tau, sigma.astype(np.int64), t, sk, compose)


@dataclass(frozen=True)
class PatternClasses:
    """The distinct patterns of a block grouped by the admissible symmetries: what is fitted, one
    canonical image per class (``offsets (r, m, dim)`` and ``mask (r, m)``, its neighbours in an
    order of their own), each pattern's class (``of (u,)``), the element taking its class's
    canonical image to its offsets (``element (u,)``, into ``symmetries``) and its neighbour
    permutation ``neighbours (u, m)`` (``X_p[j] = S C[neighbours[p, j]]``)."""

    symmetries: Symmetries
    offsets: np.ndarray
    mask: np.ndarray
    of: np.ndarray
    element: np.ndarray
    neighbours: np.ndarray
    hashes: np.ndarray  # (r,) uint64: each class's set hash
    keys: np.ndarray  # (r, m, dim) int64: each canonical image's quantised offsets (padding zero)
    table: SharedClasses | None = None  # the classes' fits across the blocks

    @property
    def count(self) -> int:
        return len(self.of)

    def operators(self, fitted: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Every pattern's operators ``(u, n_free, m, F)`` into ``out`` from the canonical images'
        ``fitted (r, n_free, m, F)``: ``H'[k, j, f] = s_k H[t(k), pi(j), f]``, by one gather of
        flat indices per batch of patterns (a copy of each operator at about memory speed) from
        the fitted operators and their negatives, so the signs come with the gather."""
        r, n_free, m, F = fitted.shape
        signed = _with_negatives(fitted)  # rows k of H, then of -H
        sym = self.symmetries
        step = max(1, MAP_ENTRIES // (n_free * m * F))
        for lo in range(0, self.count, step):
            b = slice(lo, min(self.count, lo + step))
            e = self.element[b]
            # the row H[t(k)] of each pattern's class, or -H[t(k)] where s_k is negative: (b, n_free)
            row = (self.of[b] * n_free)[:, None] + sym.free_perm[e] + sym.free_negative[e] * (r * n_free)
            at = np.multiply(row, m)[:, :, None] + self.neighbours[b][:, None, :]  # (b, n_free, m)
            if F > 1:
                at = at[..., None] * F + np.arange(F)
            np.take(signed, at.reshape(out[b].shape), out=out[b], mode="clip")  # in range by construction
        return out

    def known(self, fitted: np.ndarray) -> np.ndarray:
        """Every pattern's ``G (u, n_free, F, n_e)`` from the canonical images':
        ``G'[k, f, e'] = s_k sigma_e' G[t(k), f, tau(e')]``, by one gather from ``G`` and ``-G``."""
        r, n_free, F, n_e = fitted.shape
        sym, e = self.symmetries, self.element
        negative = sym.free_negative[e][:, :, None] ^ sym.mono_negative[e][:, None, :]  # (u, n_free, n_e)
        row = (self.of * n_free)[:, None] + sym.free_perm[e]  # (u, n_free)
        at = (row[:, :, None] * (F * n_e) + sym.mono_perm[e][:, None, :]) + negative * (r * n_free * F * n_e)
        if F > 1:
            at = at[:, :, None, :] + (np.arange(F) * n_e)[:, None]
        return np.take(_with_negatives(fitted), at.reshape(len(e), n_free, F, n_e), mode="clip")


def _with_negatives(values: np.ndarray) -> np.ndarray:
    """``values`` and ``-values``, flat, one after the other (a negation is exact: a gather from
    them is the product with a sign of one, bit for bit)."""
    flat = np.ascontiguousarray(values).reshape(-1)
    out = np.empty(2 * flat.size, dtype=flat.dtype)
    out[: flat.size] = flat
    np.negative(flat, out=out[flat.size :])
    return out


@lru_cache(maxsize=4)
def _seed(dim: int) -> np.ndarray:
    """The odd multipliers of :func:`_offset_hashes`'s linear mix, fixed (a deterministic hash)."""
    return np.random.default_rng(0).integers(1, 2**63, size=dim, dtype=np.uint64) | np.uint64(1)


def _offset_hashes(keys: np.ndarray | tuple[np.ndarray, ...], seed: np.ndarray) -> np.ndarray:
    """One 64-bit hash per integer offset ``keys (..., dim)`` (int64, or a tuple of its columns):
    a random linear mix, then the splitmix64 finaliser; wraps modulo 2^64."""
    columns = keys if isinstance(keys, tuple) else tuple(keys[..., i] for i in range(keys.shape[-1]))
    with np.errstate(over="ignore"):
        z = columns[0].view(np.uint64) * seed[0]
        for column, factor in zip(columns[1:], seed[1:], strict=True):
            z += column.view(np.uint64) * factor
        z ^= z >> np.uint64(30)
        z *= np.uint64(0xBF58476D1CE4E5B9)
        z ^= z >> np.uint64(27)
        z *= np.uint64(0x94D049BB133111EB)
        z ^= z >> np.uint64(31)
    return z


def pattern_classes(
    offsets: np.ndarray, mask: np.ndarray, symmetries: Symmetries, steps: np.ndarray | None = None
) -> PatternClasses | None:
    """The classes of the distinct patterns ``offsets (u, m, dim)`` (scaled; ``mask (u, m)``
    nonzero at a neighbour) under ``symmetries`` (module docstring), or None where no pattern is
    another's image. Off a lattice only the patterns whose invariants (each neighbour's sorted
    absolute offsets, summed as hashes) another pattern shares are classified; the others are
    classes of their own, fitted at their own offsets, so unrelated patterns (a generated domain's
    boundary) cost one pass of hashes; where fewer than one fit in :data:`SAVING` would be spared
    the fits stay as they are (None).

    Each class is fitted at one canonical image: the image of its first pattern under the element
    of least set hash, its neighbours ordered by their offsets' hashes. Both depend only on the
    pattern, not on which block holds it or which of the class's patterns came first, so the
    operators are the same however the nodes are split into blocks to the offsets' rounding; on a
    tensor grid (its ``steps`` over ``h`` given) the images are snapped to the lattice, each
    offset ``k step / h`` with its integer ``k``, so they are the same bit for bit."""
    u, m, dim = offsets.shape
    valid = np.asarray(mask) != 0
    keys = offsets * QUANTUM  # the quantisation of local._distinct_patterns
    np.round(keys, out=keys)
    keys = keys.astype(np.int64)
    keys *= valid[..., None]  # padding: zero
    if steps is None:  # only patterns that another's invariants match can be its image
        with np.errstate(over="ignore"):  # each neighbour's sorted |offsets|: the same in every image
            invariant = _offset_hashes(_sorted_magnitudes(keys), _seed(dim))
            invariant[~valid] = 0
            invariant = invariant.sum(axis=1, dtype=np.uint64)
        _, which, counts = np.unique(invariant, return_inverse=True, return_counts=True)
        candidates = np.flatnonzero(counts[which.ravel()] > 1)
        if candidates.size == 0:
            return None
    else:  # on a lattice every pattern takes its canonical image (the same in every block)
        candidates = np.arange(u)
    if len(candidates) == u:  # every pattern: the arrays themselves, no gathered copies
        found = _classes(offsets, np.asarray(mask), keys, valid, symmetries, steps)
    else:
        found = _classes(offsets[candidates], mask[candidates], keys[candidates], valid[candidates], symmetries, steps)
    if steps is None and (len(candidates) - len(found[0])) * SAVING < u:
        return None  # too few patterns are others' images to pay for the mapping: the fits as they are
    if len(candidates) == u:
        return PatternClasses(symmetries, *found)
    rest = np.setdiff1d(np.arange(u), candidates)  # classes of their own, at their own offsets
    images, masks, of_c, element_c, neighbours_c, hashes_c, keys_c = found
    of = np.empty(u, dtype=np.int64)
    of[candidates], of[rest] = of_c, len(images) + np.arange(len(rest))
    element = np.zeros(u, dtype=np.int64)
    element[candidates] = element_c
    neighbours = np.broadcast_to(np.arange(m), (u, m)).copy()
    neighbours[candidates] = neighbours_c
    return PatternClasses(
        symmetries,
        np.concatenate([images, offsets[rest]]),
        np.concatenate([masks, np.asarray(mask)[rest]]),
        of,
        element,
        neighbours,
        np.concatenate([hashes_c, np.zeros(len(rest), dtype=np.uint64)]),
        np.concatenate([keys_c, keys[rest]]),
    )


def _sorted_magnitudes(keys: np.ndarray) -> tuple[np.ndarray, ...]:
    """Each offset's absolute coordinates in increasing order, as columns (the same for all its
    images under the signed permutations), by elementwise minima and maxima (a sort, or a
    reduction over an axis of two or three, is many times slower)."""
    columns = [np.abs(keys[..., i]) for i in range(keys.shape[-1])]
    if len(columns) == 1:
        return (columns[0],)
    lo, hi = np.minimum(columns[0], columns[1]), np.maximum(columns[0], columns[1])
    if len(columns) == 2:
        return lo, hi
    return np.minimum(lo, columns[2]), np.maximum(lo, np.minimum(hi, columns[2])), np.maximum(hi, columns[2])


def _classes(offsets, mask, keys, valid, sym: Symmetries, steps):
    """:func:`pattern_classes` of patterns that may be each other's images, as the fields of
    :class:`PatternClasses` after ``symmetries``."""
    u, m, dim = offsets.shape
    # the distinct offsets of the block (by their hashes, checked), and each neighbour's (padding: the extra last)
    seed = _seed(dim)
    at_valid = np.flatnonzero(valid)  # the neighbours' flat positions
    flat = np.take(keys.reshape(-1, dim), at_valid, axis=0)
    first, inverse = first_and_inverse(_offset_hashes(flat, seed))
    vectors = flat[first]  # (n_v, dim)
    if not (np.take(vectors, inverse.ravel(), axis=0) == flat).all():  # two offsets with one hash: compared whole
        first, inverse = distinct_rows(flat)
        vectors = flat[first]
    n_v = len(vectors)
    index = np.full(u * m, n_v, dtype=np.int64)
    index[at_valid] = inverse.ravel()
    index = index.reshape(u, m)
    own = _offset_hashes(vectors, seed)
    order = np.argsort(own)  # sorted already unless compared whole
    # the elements' images of every offset, a few elements at a time (temporaries near CLASS_ENTRIES):
    # their hashes, which of the block's offsets each is, and each pattern's set hash under each element
    hashes = np.zeros((sym.count, n_v + 1), dtype=np.uint64)  # each offset's image's hash (padding 0)
    act = np.full((sym.count, n_v + 1), n_v, dtype=np.int64)  # the offset each element maps each to (-1: none)
    sets = np.empty((sym.count, u), dtype=np.uint64)
    step = max(1, CLASS_ENTRIES // max(1, n_v * dim, u * m))
    for lo in range(0, sym.count, step):
        g = slice(lo, min(sym.count, lo + step))
        images = vectors[:, sym.perm[g]] * sym.signs[None, g, :]  # (n_v, g, dim)
        hashes[g, :n_v] = _offset_hashes(images, seed).T
        at = order[np.minimum(np.searchsorted(own, hashes[g, :n_v], sorter=order), n_v - 1)]  # (g, n_v)
        act[g, :n_v] = np.where(np.all(vectors[at] == images.transpose(1, 0, 2), axis=2), at, -1)
        with np.errstate(over="ignore"):  # order-free: a set's hash is the sum of its offsets' (modulo 2^64)
            sets[g] = np.take(hashes[g], index, axis=1).sum(axis=2, dtype=np.uint64)
    best = np.argmin(sets, axis=0)  # the element taking each pattern to its canonical image
    lead, klass = first_and_inverse(sets[best, np.arange(u)])
    rep = lead[klass]  # each pattern's class's first pattern
    # p's offsets as the image of its representative's: X_p[j] = S X_rep[match[p, j]], checked exactly
    element = sym.compose[best, best[rep]]
    match, ok = _matches(index, valid, rep, act, element, sym.compose[element, 0], n_v)
    if not np.all(ok):  # a hash collision: those patterns are classes of their own
        rep = np.where(ok, rep, np.arange(u))
        match[~ok] = np.arange(m)
    leads, of = np.unique(rep, return_inverse=True)
    of = of.ravel()
    # the canonical images: each lead's image under its element, neighbours by their hashes (padding last)
    g_lead = best[leads]
    own_order = hashes[g_lead[:, None], index[leads]]
    own_order[~valid[leads]] = np.iinfo(np.uint64).max
    canonical = np.argsort(own_order, axis=1, kind="stable")  # (r, m): C[i] = S X_lead[canonical[i]]
    images = offsets[leads[:, None], canonical]
    if steps is not None:  # on the lattice: k step / h, whichever node the image came from, where the
        # offsets are the lattice's to the quantisation (nodes within 1e-9 of a step of it keep theirs)
        steps = np.asarray(steps, dtype=float)
        snapped = np.round(images / steps) * steps
        close = np.all(np.abs(snapped - images) <= 0.5 / QUANTUM, axis=(1, 2))
        images = np.where(close[:, None, None], snapped, images)
    images = _applied(images, sym.perm[g_lead], sym.signs[g_lead])
    masks = np.asarray(mask)[leads[:, None], canonical]
    position = np.empty_like(canonical)  # X_lead[k] = S^-1 C[position[k]]
    position[np.arange(len(leads))[:, None], canonical] = np.arange(m)
    neighbours = position[of[:, None], match]
    image_keys = _applied(keys[leads[:, None], canonical], sym.perm[g_lead], sym.signs[g_lead])
    image_keys[masks == 0] = 0
    class_hashes = sets[g_lead, leads]
    return images, masks, of, sym.compose[best, 0], neighbours, class_hashes, image_keys


def first_and_inverse(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(values, return_index=True, return_inverse=True)[1:]`` of a 1-D array: where each
    distinct value (ascending) first occurs and each entry's distinct number, from one stable sort
    (the first of each run of equal values is its first occurrence), without the distinct values
    themselves: two thirds of numpy's time on a block's few thousand offset hashes."""
    order = np.argsort(values, kind="stable")
    ordered = values[order]
    starts = np.empty(len(values), dtype=bool)
    starts[:1] = True
    np.not_equal(ordered[1:], ordered[:-1], out=starts[1:])
    inverse = np.empty(len(values), dtype=np.int64)
    inverse[order] = np.cumsum(starts) - 1
    return order[starts], inverse


#: The largest table of each pattern's position of each offset (patterns times distinct offsets)
#: that :func:`_matches` builds; beyond, it sorts.
POSITIONS = 2**22


def _matches(index, valid, rep, act, element, inverse, n_v):
    """``match (u, m)`` with ``X_p[j] = S_p X_rep[match[p, j]]`` for every pattern and whether it
    holds exactly (``ok (u,)``), from the distinct offsets' numbers ``index (u, m)`` (``n_v`` at
    padding), each pattern's representative, what each element does to them (``act``), each
    pattern's element ``S_p`` and its inverse."""
    u, m = index.shape
    counts = valid.sum(axis=1)
    if u * (n_v + 1) <= POSITIONS:  # a table of each pattern's position of each offset: gathers, no sorts
        pulled = act[inverse[:, None], index]  # the offset S_p^-1 X_p[j], -1 where not one of the block's
        where = np.full(u * (n_v + 1), -1, dtype=np.int64)  # rows (u, n_v + 1), flat
        where[np.arange(0, u * (n_v + 1), n_v + 1)[:, None] + index] = np.arange(m)  # padding: a padded position
        at = (rep * (n_v + 1))[:, None] + np.maximum(pulled, 0)
        match = np.where(pulled >= 0, np.take(where, at), -1)
        ok = np.all(match >= 0, axis=1) & (counts == counts[rep])
        return np.maximum(match, 0), ok
    mapped = act[element[:, None], index[rep]]  # the representative's offsets, mapped
    mine, theirs = np.argsort(index, axis=1), np.argsort(mapped, axis=1)
    ok = np.all(np.take_along_axis(index, mine, axis=1) == np.take_along_axis(mapped, theirs, axis=1), axis=1)
    match = np.empty((u, m), dtype=np.int64)
    np.put_along_axis(match, mine, theirs, axis=1)
    return match, ok


def _applied(offsets: np.ndarray, perm: np.ndarray, signs: np.ndarray) -> np.ndarray:
    """``S_r X_r`` for offsets ``(r, m, dim)`` and one signed permutation per row ``(r, dim)``."""
    r, m, dim = offsets.shape
    at = np.arange(0, r * m * dim, dim).reshape(r, m, 1) + perm[:, None, :]  # offsets[r, j, perm[r, i]], flat
    return np.take(np.ascontiguousarray(offsets).reshape(-1), at) * signs[:, None, :]


class SharedClasses:
    """The classes' fits across the blocks of one call of
    :func:`~dtmgen.runtime.local.local_fits` on a tensor grid (whose distinct patterns are few and
    whose canonical images are snapped to the lattice, so they do not depend on the block): the
    first block to name a class fits it, the others take its operators (waiting for them where
    that block is still at work; a future, which carries its error where it failed). Every
    block fits its own classes before it waits, so none waits on a block that waits on it. A
    class is taken only where its canonical image's quantised offsets are the same, not on the
    hash alone."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._fits: dict[int, tuple[np.ndarray, Future]] = {}

    def claim(self, classes: PatternClasses) -> tuple[list[tuple[int, Future | None]], list[tuple[int, Future]]]:
        """The classes this block fits (with the future it fills, None where not shared) and
        those it takes from other blocks."""
        mine, theirs = [], []
        with self._lock:
            for c, (key, image) in enumerate(zip(classes.hashes.tolist(), classes.keys, strict=True)):
                entry = self._fits.get(key)
                if entry is None:
                    future: Future = Future()
                    self._fits[key] = (image, future)
                    mine.append((c, future))
                elif np.array_equal(entry[0], image):
                    theirs.append((c, entry[1]))
                else:  # a hash shared by different images: fitted here, not shared
                    mine.append((c, None))
        return mine, theirs


def _fit_classes(fit, patterns, classes: PatternClasses, **kwargs):
    """The fits of the classes' canonical images (operators, conditions, ``G`` or None), those
    of classes an earlier block fitted taken from it (:class:`SharedClasses`)."""
    chosen = replace(patterns, offsets=classes.offsets, mask=classes.mask, out=None, mirrors=None)
    if classes.table is None:
        return fit(chosen, **kwargs)
    mine, theirs = classes.table.claim(classes)
    rows = np.array([c for c, _ in mine], dtype=np.int64)
    try:
        own = (
            fit(replace(chosen, offsets=chosen.offsets[rows], mask=chosen.mask[rows]), **kwargs) if len(rows) else None
        )
    except BaseException as error:  # the blocks waiting on these classes raise it too
        for _, future in mine:
            if future is not None:
                future.set_exception(error)
        raise
    for i, (_, future) in enumerate(mine):
        if future is not None:
            future.set_result(tuple(None if part is None else part[i] for part in own))
    taken = [(c, future.result()) for c, future in theirs]
    example = own if own is not None else tuple(None if part is None else part[None] for part in taken[0][1])
    r = len(classes.offsets)
    parts = tuple(None if part is None else np.empty((r, *part.shape[1:])) for part in example)
    for k, part in enumerate(parts):
        if part is None:
            continue
        if len(rows):
            part[rows] = own[k]
        for c, values in taken:
            part[c] = values[k]
    return parts


def shared_fit(fit, patterns, **kwargs):
    """``fit(patterns, **kwargs)`` (a least-squares fit of a
    :class:`~dtmgen.runtime.methods.PatternBlock`: operators, conditions and ``G`` or None) at the
    canonical images of ``patterns.mirrors`` only, mapped to every pattern; ``fit`` itself where
    the block has no classes."""
    classes = patterns.mirrors
    if classes is None:
        return fit(patterns, **kwargs)
    operators, condition, G = _fit_classes(fit, patterns, classes, **kwargs)
    out = classes.operators(operators, patterns.operators(operators.shape[1:]))
    return out, condition[classes.of], None if G is None else classes.known(G)
