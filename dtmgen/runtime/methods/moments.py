"""The moment systems shared by DTM-I, DTM-II and DTM-III, on distinct neighbour patterns.

Each free coefficient ``b`` of the reduced basis is paired with a test function built from the
kernel derivative ``D^b W`` (our reading of Eq. 4.44: the tests match the free coefficients one to
one), and the tests give the square system ``A a = B T + C`` per node: ``A`` the tests' moments
of the basis, ``B`` their weights on the neighbours' values, ``C`` their moments of the known part.
What a test row is differs per method (:meth:`MomentMethod.test`); forming, solving and checking
the system is shared here."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cache

import numpy as np

from ..local_algebra import inverse_with_condition, pattern_batches
from .base import BlockFit, BlockNodes, LocalMethod, PatternBlock, known_offset


@dataclass(frozen=True)
class MomentSystem:
    """The moment equations ``A a = B T + C`` of a moment method on distinct patterns."""

    local: np.ndarray  # A^-1 B (u, n_free, m, F)
    inverse: np.ndarray  # A^-1 (u, n_free, n_free)
    condition: np.ndarray  # of A (u,)
    known: np.ndarray  # each test row's moments of the monomials (u, n_free, n_e), against the known part
    terms: list = dataclasses.field(
        default_factory=list
    )  # dtm2: its derivative terms (row, field, gamma, weights (u, m))


@dataclass(frozen=True)
class TestRow:
    """One test function's equation on a batch of patterns: its moments of the basis (the row of
    ``A``, ``(u, n_free)``) and of the monomials (against the known part, ``(u, n_e)``), and its
    weights on the neighbours' values of its field (``(u, m)``). DTM-II also gives the terms whose
    data derivatives come from the neighbours' fits, ``(gamma, weights (u, m))``."""

    row: np.ndarray
    moment: np.ndarray
    data_weight: np.ndarray
    terms: tuple = ()


class TestFunctions:
    """The kernel derivatives ``D^d W`` at a batch of patterns' neighbours and the basis values
    ``D^d P`` (with the monomials), each evaluated once per derivative ``d`` (cached)."""

    def __init__(self, patterns: PatternBlock):
        self.patterns, self.zero = patterns, (0,) * patterns.offsets.shape[-1]
        off, mask, kernel, columns = patterns.offsets, patterns.mask, patterns.kernel, patterns.columns
        module, basis = patterns.module, patterns.basis

        @cache
        def weight_of(derivative: tuple[int, ...]) -> np.ndarray:  # D^d W at the neighbours, once per d
            return kernel(off, derivative) * mask

        @cache
        def values_of(derivative: tuple[int, ...]):  # the basis D^d P and monomials, once per d
            phi, mono = basis.values(module, off, derivative)
            return (phi if columns is None else phi * columns[:, None, None, :]), mono

        self.weight, self.values = weight_of, values_of


def kernel_derivative_tests(tests: TestFunctions) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """DTM-III's tests ``D^b W`` (Eq. 4.44) for every free coefficient ``b`` at once: the rows of
    ``A`` ``(u, n_free, n_free)``, their moments of the monomials ``(u, n_free, n_e)`` and the
    weights ``(u, n_free, m)``, by one product per field with the basis and one with the monomials
    (one-row products per coefficient cost twice as much on 10^5 scattered nodes)."""
    phi0, mono0 = tests.values(tests.zero)
    free = tests.patterns.basis.free
    weights = np.stack([tests.weight(tuple(beta)) for _, beta in free], axis=1)
    fields = np.array([field for field, _ in free])
    rows = np.empty((len(weights), len(free), phi0.shape[-1]))
    for field in np.unique(fields):
        at = np.flatnonzero(fields == field)
        rows[:, at] = weights[:, at] @ phi0[:, :, field, :]
    return rows, weights @ mono0, weights


class MomentMethod(LocalMethod):
    """A method whose local fit is a square moment system (module docstring)."""

    def test(self, tests: TestFunctions, field: int, beta: tuple[int, ...]) -> TestRow:
        """The test function paired with free coefficient ``beta`` of ``field``."""
        raise NotImplementedError

    def stacked_tests(self, tests: TestFunctions) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Every test row at once, where the method forms them so: the rows of ``A`` ``(u, n_free,
        n_free)``, their moments of the monomials ``(u, n_free, n_e)`` and their weights on their
        fields' values ``(u, n_free, m)``; None (the default): one :meth:`test` per free coefficient."""
        return None

    def fit(self, patterns: PatternBlock, nodes: BlockNodes) -> BlockFit:
        system, _ = self.systems(patterns)
        offset, condition = self.offsets(system, patterns, nodes, self.name)
        return BlockFit(patterns.placed(system.local), nodes.pattern, offset, condition)

    def offsets(self, system: MomentSystem, patterns: PatternBlock, nodes: BlockNodes, label: str):
        """Check a moment system's conditions; its offsets o = A^-1 C, C_k = -sum_j w_kj kappa_j
        (the moments against each node's own known part)."""
        basis = patterns.basis
        condition = system.condition[nodes.gather]
        nodes.check(condition, label)
        if nodes.sources is None or basis.known is None:
            return np.zeros((nodes.count, basis.n_free)), condition
        own = np.equal.outer([f for f, _ in basis.free], np.arange(basis.fields))  # (n_free, F)
        G_u = np.einsum("uik,uke,kf->uife", system.inverse, system.known, own)  # (u, n_free, F, n_e)
        return known_offset(G_u, basis.known, nodes.gather, nodes.sources), condition

    def systems(self, patterns: PatternBlock) -> tuple[MomentSystem, MomentSystem | None]:
        """The moment systems of the patterns, in batches of patterns (each writing into the one
        set of outputs); a method whose terms the coupling keeps per pattern (DTM-II) in one, with
        the DTM-III system of the same tests (its derivative estimates at the neighbours)."""
        basis = patterns.basis
        u, width = patterns.mask.shape
        n_free, fields, n_e = basis.n_free, basis.fields, len(basis.exponents)
        batches = pattern_batches(u, width * max(fields * n_free, n_e))
        if self.couples_neighbours:
            return self.batch(patterns)
        if len(batches) == 1:
            return self.batch(patterns, patterns.operators((n_free, width, fields)))
        local = patterns.operators((n_free, width, fields))
        inverse = np.empty((u, n_free, n_free))
        condition = np.empty(u)
        known = np.empty((u, n_free, n_e))
        for batch in batches:
            part, _ = self.batch(patterns.rows(batch), local[batch])
            if not np.may_share_memory(part.local, local):
                local[batch] = part.local
            inverse[batch], condition[batch], known[batch] = part.inverse, part.condition, part.known
            del part
        return MomentSystem(local, inverse, condition, known, []), None

    def batch(self, patterns: PatternBlock, out: np.ndarray | None = None) -> tuple[MomentSystem, MomentSystem | None]:
        """:meth:`systems` on one batch of patterns (``A^-1 B`` written into ``out`` where given)."""
        basis, columns = patterns.basis, patterns.columns
        u, width = patterns.mask.shape
        tests = TestFunctions(patterns)
        if (stacked := self.stacked_tests(tests)) is not None:
            A, moments, weights = stacked
            B = np.zeros((u, len(basis.free), width, basis.fields))
            for row, (field, _) in enumerate(basis.free):
                B[:, row, :, field] = weights[:, row]
            return self.rescaled(solve_moments(A, B, moments, out=out), columns), None
        rows = []  # (u, n_free) per free coefficient: the test row of the basis
        B = np.zeros((u, len(basis.free), width, basis.fields))  # (u, n_free, m, F): each test's weights on the values
        known = []  # (u, n_e): its moments of the monomials, against the known part (sources)
        terms = []  # dtm2: (row, field, gamma, weights over neighbours)
        for field, beta in basis.free:
            test = self.test(tests, field, tuple(beta))
            terms.extend((len(rows), field, gamma, weight) for gamma, weight in test.terms)
            B[:, len(rows), :, field] = test.data_weight  # the same for DTM-III's tests
            rows.append(test.row)
            known.append(test.moment)
        system = solve_moments(np.stack(rows, axis=1), B, np.stack(known, axis=1), terms, out)
        system = self.rescaled(system, columns)
        if not self.couples_neighbours:
            return system, None
        # DTM-II: the DTM-III fits behind its derivative estimates, their rows formed as DTM-III forms them
        rows, moments, _ = kernel_derivative_tests(tests)
        return system, solve_moments(rows, B, moments)

    @staticmethod
    def rescaled(system: MomentSystem, columns: np.ndarray | None) -> MomentSystem:
        """The equilibrated coefficients back in the common scaling (a varying spacing's columns),
        in place."""
        if columns is not None:
            np.multiply(system.local, columns[:, :, None, None], out=system.local)
            np.multiply(system.inverse, columns[:, :, None], out=system.inverse)
        return system


def solve_moments(A: np.ndarray, B: np.ndarray, known: np.ndarray, terms=(), out=None) -> MomentSystem:
    """``A^-1``, ``A^-1 B`` and the condition of ``A``.

    ``A^-1`` is the LU inverse, with the 1-norm condition ``||A||_1 ||A^-1||_1`` (within a factor
    ``n_free`` of the 2-norm one, and free given the inverse: the singular values alone cost 3.5
    times the LU inverse on 10^5 scattered dtm3 patterns), where that is below
    :data:`~dtmgen.runtime.local_algebra.INVERSE_CONDITION`; elsewhere the SVD pseudo-inverse (zero
    singular values dropped) and the singular values' ratio
    (:func:`~dtmgen.runtime.local_algebra.inverse_with_condition`). ``A^-1 B`` is written into
    ``out`` where that is a C-contiguous array of ``B``'s shape (the operators' own rows)."""
    Ainv, condition = inverse_with_condition(A)
    u, k = B.shape[:2]
    target = out.reshape(u, k, -1) if out is not None and out.flags.c_contiguous and out.shape == B.shape else None
    local = np.matmul(Ainv, B.reshape(u, k, -1), out=target).reshape(B.shape)
    return MomentSystem(local, Ainv, condition, known, list(terms))
