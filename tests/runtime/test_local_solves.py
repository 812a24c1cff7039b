"""The least-squares local solves (runtime/local_algebra.least_squares_pseudo_inverse): the condition
number is the 1-norm condition of the design's triangular factor, whichever solve gives it; the
normal equations by Cholesky where the design is well conditioned, QR where it is not; refusals name
the node and the number."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

import dtmgen.runtime.local_algebra as algebra
from dtmgen.runtime.local_algebra import (
    INVERSE_CONDITION,
    NORMAL_CONDITION,
    LocalSystemError,
    batched_cholesky,
    least_squares_pseudo_inverse,
)
from dtmgen.runtime.methods import REGISTRY
from tests.runtime.test_methods import _basis_at, _nodes, _patterns, _weight


def _designs(count: int, rows: int, cols: int, seed: int, decay: float = 0.0) -> np.ndarray:
    """Random tall designs ``U diag(s) V^T`` (random orthonormal ``U``, ``V``) whose singular
    values fall from 1 to ``10^-decay``: 2-norm conditions ``10^decay`` that no scaling of the
    columns removes (graded columns alone leave Cholesky accurate)."""
    rng = np.random.default_rng(seed)
    u, _ = np.linalg.qr(rng.standard_normal((count, rows, cols)))
    v, _ = np.linalg.qr(rng.standard_normal((count, cols, cols)))
    if decay == 0.0:
        return rng.standard_normal((count, rows, cols))
    return (u * np.logspace(0, -decay, cols)) @ v.transpose(0, 2, 1)


def _relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Each matrix's largest difference over its largest entry."""
    return np.abs(a - b).max(axis=(1, 2)) / np.abs(b).max(axis=(1, 2))


@pytest.mark.parametrize("how", ["normal", "qr"])
@pytest.mark.parametrize(("decay", "tolerance"), [(0.0, 1e-10), (2.5, 1e-9), (7.0, 1e-7)])
def test_the_condition_is_the_1_norm_condition_of_the_triangular_factor(how, decay, tolerance):
    """Against numpy's ``cond(R, 1)`` of the QR factor, on random designs and on ill-conditioned
    ones (graded columns, conditions to about 1e7), and within a factor of the unknowns ``k`` of
    numpy's 2-norm condition of the design (``kappa_2 / k <= kappa_1 <= k kappa_2``)."""
    design = _designs(40, 30, 9, seed=int(decay * 10), decay=decay)
    pinv, condition = least_squares_pseudo_inverse(design, how)
    _, r = np.linalg.qr(design)
    assert np.allclose(condition, np.linalg.cond(r, 1), rtol=tolerance, atol=0)
    two_norm = np.linalg.cond(design)
    k = design.shape[-1]
    assert (condition <= k * two_norm).all() and (condition >= two_norm / k).all()
    assert (condition < INVERSE_CONDITION).all()
    assert (_relative(pinv, np.linalg.pinv(design)) < 1e-15 * two_norm**2 + 1e-13).all()


def test_normal_equations_where_well_conditioned_and_qr_where_not():
    """One batch of well and ill-conditioned designs: the nodes past NORMAL_CONDITION take QR and
    have QR's pseudo-inverses to 1e-10 (without the fallback, Cholesky's differ by more), the others
    Cholesky's, which agree with QR's to the rounding the normal equations square."""
    good = _designs(30, 30, 9, seed=1)
    ill = _designs(10, 30, 9, seed=2, decay=6.0)
    design = np.concatenate([good, ill])[np.random.default_rng(3).permutation(40)]
    past = np.linalg.cond(design) > 1e5
    assert past.sum() == 10
    normal, condition = least_squares_pseudo_inverse(design, "normal")
    qr, qr_condition = least_squares_pseudo_inverse(design, "qr")
    assert (condition[past] >= NORMAL_CONDITION).all() and (condition[~past] < NORMAL_CONDITION).all()
    assert (_relative(normal[past], qr[past]) <= 1e-10).all()
    assert np.allclose(condition[past], qr_condition[past], rtol=1e-10)
    assert (_relative(normal[~past], qr[~past]) <= 1e-12).all()
    with pytest.MonkeyPatch.context() as patch:  # Cholesky throughout: the ill-conditioned ones lose digits
        patch.setattr(algebra, "NORMAL_CONDITION", np.inf)
        cholesky, _ = least_squares_pseudo_inverse(design, "normal")
    assert (_relative(cholesky[past], qr[past]) > 1e-10).all()
    assert np.array_equal(cholesky[~past], normal[~past])


def test_a_rank_deficient_design_is_reported_rank_deficient_under_every_solve():
    """A repeated column: the SVD solves that node under every solve, its condition (the singular
    values' ratio) past what double precision resolves, which the refusal calls rank-deficient."""
    design = _designs(4, 20, 6, seed=5)
    design[1, :, 5] = design[1, :, 4]
    s = np.linalg.svd(design[1], compute_uv=False)
    for how in ("normal", "qr", "svd"):
        _, condition = least_squares_pseudo_inverse(design, how)
        assert condition[1] > 1e15 and condition[1] == pytest.approx(s[0] / s[-1], rel=1e-6)
        assert (condition[[0, 2, 3]] < 100).all()


def test_batched_cholesky_isolates_the_matrices_it_cannot_factor():
    rng = np.random.default_rng(9)
    a = rng.standard_normal((7, 12, 5))
    normal = a.transpose(0, 2, 1) @ a
    normal[2] = -np.eye(5)  # not positive definite
    normal[5, 0, 0] = -1.0
    lower, factored = batched_cholesky(normal)
    assert factored.tolist() == [True, True, False, True, True, False, True]
    assert np.array_equal(lower[factored], np.linalg.cholesky(normal[factored]))
    assert not lower[~factored].any()


def test_a_least_squares_fit_past_the_cholesky_limit_has_qr_s_operators():
    """SSPH order 3 on an interior pattern (condition 5.6) and a one-sided edge pattern (283, past
    NORMAL_CONDITION): the edge's operators are QR's to 1e-10, the interior's Cholesky's. With the
    neighbours squeezed towards a diagonal line both are QR's, where Cholesky's would
    differ from them by more than 1e-10."""
    normal, _, _ = _patterns("ssph", "ssph", "normal")
    qr, _, _ = _patterns("ssph", "ssph", "qr")
    squeeze = np.array([[1.0, 1.0], [0.0, 1e-2]])  # y' = x + y / 100: the x and y' monomials nearly collinear
    for patterns, qr_patterns, past in ((normal, qr, [False, True]), *[(
        dataclasses.replace(normal, offsets=normal.offsets @ squeeze),
        dataclasses.replace(qr, offsets=qr.offsets @ squeeze),
        [True, True],
    )]):  # fmt: skip
        fit = REGISTRY["ssph"].fit(patterns, _nodes())
        qr_fit = REGISTRY["ssph"].fit(qr_patterns, _nodes())
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(algebra, "NORMAL_CONDITION", np.inf)
            cholesky = REGISTRY["ssph"].fit(patterns, _nodes())
        assert ((fit.condition >= NORMAL_CONDITION) == past).all()
        assert np.allclose(fit.condition, qr_fit.condition, rtol=1e-8)
        to_qr = _relative(fit.operators[..., 0], qr_fit.operators[..., 0])
        assert (to_qr[past] <= 1e-10).all() and (to_qr <= 1e-9).all()
        unchanged = ~np.array(past)
        assert np.array_equal(fit.operators[unchanged], cholesky.operators[unchanged])
    assert (_relative(cholesky.operators[..., 0], qr_fit.operators[..., 0]) > 1e-10).all()


@pytest.mark.parametrize("how", ["normal", "qr"])
def test_a_refused_least_squares_fit_names_the_node_and_its_condition_number(how):
    """The refusal quotes the worst node's 1-norm condition of ``R`` (numpy's, from the weighted
    design written out neighbour by neighbour)."""
    patterns, _, kernel = _patterns("ssph", "ssph", how)
    expected = []
    for p in range(2):
        P, W = _basis_at(patterns, p), _weight(patterns, kernel, p)
        expected.append(np.linalg.cond(np.linalg.qr(np.sqrt(W)[:, None] * P)[1], 1))
    worst = int(np.argmax(expected))
    with pytest.raises(LocalSystemError) as refused:
        REGISTRY["ssph"].fit(patterns, _nodes(max_condition=1.0))
    message = str(refused.value)
    where = rf"ssph: the local system of node {worst} at \[0\.0, 0\.0\] \(40 neighbours\) has condition"
    assert re.search(where, message)
    quoted = float(re.search(r"condition number (\S+) \(limit 1e\+00\)", message).group(1))
    assert quoted == pytest.approx(expected[worst], rel=1e-3)
