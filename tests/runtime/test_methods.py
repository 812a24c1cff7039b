"""The methods' local fits, one module each (dtmgen/runtime/methods/): the registry, and each
method's fit of one block of neighbour patterns against its equations written out neighbour by
neighbour (Eq. 3.5-3.10, 4.14-4.21, 4.23-4.35, 4.39/4.44)."""

from __future__ import annotations

from importlib.util import find_spec
from itertools import product
from math import comb

import numpy as np
import pytest

from dtmgen.codegen.cache import cached_module
from dtmgen.options import LOCAL_SOLVES, METHODS, SolveOptions
from dtmgen.runtime.kernels import Kernel
from dtmgen.runtime.local import FitSettings, ScaledBasis
from dtmgen.runtime.local_algebra import LocalSystemError
from dtmgen.runtime.methods import REGISTRY, BlockNodes, LocalMethod, PatternBlock, method_named

H = 0.25


def test_the_registry_names_every_method_of_the_options_once():
    assert tuple(REGISTRY) == METHODS
    for name, method in REGISTRY.items():
        assert isinstance(method, LocalMethod) and method.name == name and method_named(name) is method
        assert "Eq." in method.thesis or "§" in method.thesis
    with pytest.raises(ValueError, match=r"unknown method 'dtm5'; choose one of \['ssph', 'dtm1'"):
        method_named("dtm5")


def test_the_registry_says_what_each_method_takes():
    flags = {
        n: (m.least_squares, m.varying_spacing, m.node_dependent, m.couples_neighbours) for n, m in REGISTRY.items()
    }
    assert flags == {
        "ssph": (True, True, False, False),
        "dtm1": (False, False, False, False),
        "dtm2": (False, False, False, True),
        "dtm3": (False, True, True, False),
        "dtm4": (True, True, True, False),
    }


def test_fit_settings_carry_the_options_and_refuse_unknown_names():
    options = SolveOptions(method="dtm4", local_solve="svd", max_condition=1e9, share_patterns=False)
    settings = FitSettings.of(options)
    assert settings == FitSettings("dtm4", "svd", 1e9, False) and settings.fit is REGISTRY["dtm4"]
    with pytest.raises(ValueError, match="unknown method"):
        FitSettings("fem")
    with pytest.raises(
        ValueError, match=rf"unknown local solve 'lu'; choose one of {list(LOCAL_SOLVES)!r}".replace("[", r"\[")
    ):
        FitSettings("ssph", local_solve="lu")


# -- one block of two patterns: an interior node of a 2D grid and an edge node ------------------
def _patterns(family: str, method: str, local_solve: str = "qr"):
    module = cached_module("poisson2d", 3, None, family)
    kernel = Kernel.make("rsgf", 4.0)
    grid = np.array([(i, j) for i, j in product(range(-4, 5), repeat=2) if i * i + j * j < 16], dtype=float)
    edge = grid[grid[:, 1] >= 0]
    m = len(grid)
    offsets = np.zeros((2, m, 2))
    mask = np.zeros((2, m))
    offsets[0], mask[0] = grid, 1.0
    offsets[1, : len(edge)], mask[1, : len(edge)] = edge, 1.0
    basis = ScaledBasis.from_module(module, H)
    return PatternBlock(module, basis, offsets, mask, kernel, local_solve), module, kernel


def _nodes(count: int = 2, sources=None, max_condition: float = 1e12) -> BlockNodes:
    return BlockNodes(
        np.arange(count), slice(None), np.zeros((count, 2)), np.full(count, 40), np.ones(count, dtype=bool),
        range(count), sources, max_condition, slice(0, count),
    )  # fmt: skip


def _basis_at(patterns: PatternBlock, p: int, derivative=(0, 0)) -> np.ndarray:
    """The basis ``D^d P`` at pattern ``p``'s real neighbours ``(m_p, n_free)``, one field."""
    real = patterns.mask[p] > 0
    phi, _ = patterns.basis.values(patterns.module, patterns.offsets[p][real], derivative)
    return phi[:, 0, :]


def _weight(patterns, kernel, p, derivative=(0, 0)):
    real = patterns.mask[p] > 0
    return kernel(patterns.offsets[p][real][None], derivative)[0]


@pytest.mark.parametrize(("method", "family"), [("ssph", "ssph"), ("dtm4", "dtm")])
@pytest.mark.parametrize(
    "local_solve",
    [
        pytest.param(s, marks=pytest.mark.skipif(s == "compiled" and find_spec("numba") is None, reason="no numba"))
        for s in LOCAL_SOLVES
    ],
)
def test_least_squares_fits_are_the_weighted_least_squares_solutions(method, family, local_solve):
    """SSPH (Eq. 3.9-3.10: C Q = D F, the normal equations) and DTM-IV: the operator of each
    pattern is ``C^-1 D`` with ``C = sum_j W_j P_j P_j^T``, ``D_j = W_j P_j``."""
    patterns, _, kernel = _patterns(family, method, local_solve)
    fit = REGISTRY[method].fit(patterns, _nodes())
    for p in range(2):
        P, W = _basis_at(patterns, p), _weight(patterns, kernel, p)
        C = P.T @ (W[:, None] * P)
        expected = np.linalg.solve(C, P.T * W)  # (n_free, m_p)
        got = fit.operators[p, :, : len(W), 0]
        assert np.abs(got - expected).max() <= 1e-9 * np.abs(expected).max()
        assert not fit.operators[p, :, len(W) :].any()  # padding takes no weight
        assert fit.condition[p] > 1


def test_the_ssph_fit_reproduces_a_cubic_s_taylor_coefficients():
    """Golden: the full basis of degree 3 fitted to a cubic's values gives its Taylor coefficients
    at the node (scaled by h^degree) exactly, on the interior and on the one-sided edge pattern."""
    patterns, module, _ = _patterns("ssph", "ssph")
    fit = REGISTRY["ssph"].fit(patterns, _nodes())
    exps = np.asarray(module.EXPONENTS)
    rng = np.random.default_rng(3)
    coefficients = rng.standard_normal(len(exps))  # of the cubic in physical offsets
    for p in range(2):
        x = patterns.offsets[p] * H
        values = (np.prod(x[:, None, :] ** exps[None], axis=-1) @ coefficients) * patterns.mask[p]
        scaled = fit.operators[p, :, :, 0] @ values
        assert np.allclose(scaled * patterns.basis.unscale, coefficients, rtol=1e-9, atol=1e-9)


def _moment_reference(patterns, kernel, p, method):
    """``A^-1 B`` of the moment methods written out per free coefficient ``b`` and neighbour ``j``."""
    P0 = _basis_at(patterns, p)
    rows, weights = [], []
    for _, beta in patterns.basis.free:
        beta = tuple(beta)
        wb = _weight(patterns, kernel, p, beta)
        if method == "dtm3":  # Eq. 4.44: sum_j D^b W_j P_j a = sum_j D^b W_j T_j
            row, weight = wb @ P0, wb
        elif method == "dtm1":  # Eq. 4.21: sum_j W_j D^b P_j a = (-1)^|b| sum_j D^b W_j T_j
            row, weight = _weight(patterns, kernel, p) @ _basis_at(patterns, p, beta), (-1) ** sum(beta) * wb
        else:  # dtm2, Eq. 4.24-4.35: sum_j D^b (W P)_j by Leibniz; the g = 0 term's weight on T_j
            row = sum(
                comb(beta[0], g0)
                * comb(beta[1], g1)
                * _weight(patterns, kernel, p, (beta[0] - g0, beta[1] - g1))
                @ _basis_at(patterns, p, (g0, g1))
                for g0 in range(beta[0] + 1)
                for g1 in range(beta[1] + 1)
            )
            weight = wb
        rows.append(row)
        weights.append(weight)
    return np.linalg.solve(np.array(rows), np.array(weights))


@pytest.mark.parametrize("method", ["dtm1", "dtm2", "dtm3"])
def test_moment_fits_solve_their_test_functions_equations(method):
    patterns, _, kernel = _patterns("dtm", method)
    fit = REGISTRY[method].fit(patterns, _nodes())
    for p in range(2):
        expected = _moment_reference(patterns, kernel, p, method)
        got = fit.operators[p, :, : expected.shape[1], 0]
        assert np.abs(got - expected).max() <= 1e-9 * np.abs(expected).max()
    assert (fit.coupling is not None) == (method == "dtm2")


def test_dtm2_keeps_its_data_derivative_terms_and_the_dtm3_fits_behind_them():
    """Each Leibniz term with a data derivative ``D^g T_j`` (g != 0) is kept with its weights
    ``C(b, g) D^(b-g) W_j``; the estimates are the DTM-III fits of the same patterns."""
    patterns, _, kernel = _patterns("dtm", "dtm2")
    fit = REGISTRY["dtm2"].fit(patterns, _nodes())
    dtm3 = REGISTRY["dtm3"].fit(patterns, _nodes())
    two_hop = fit.coupling
    assert np.array_equal(two_hop.estimates, dtm3.operators)
    free = [tuple(b) for _, b in patterns.basis.free]
    expected = {
        (r, g): comb(b[0], g[0]) * comb(b[1], g[1])
        for r, b in enumerate(free)
        for g in product(range(b[0] + 1), range(b[1] + 1))
        if any(g)
    }
    assert {(r, tuple(g)) for r, _, g, _ in two_hop.terms} == set(expected)
    for r, field, gamma, weight in two_hop.terms:
        minus = (free[r][0] - gamma[0], free[r][1] - gamma[1])
        for p in range(2):
            want = expected[(r, tuple(gamma))] * _weight(patterns, kernel, p, minus)
            assert field == 0 and np.allclose(weight[p][patterns.mask[p] > 0], want, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("method", ["dtm3", "dtm4"])
def test_node_dependent_fits_equal_the_shared_ones_where_every_node_has_the_same_reduction(method):
    """The factored fits (right factors per pattern, left factors per node) with each node's
    reduction the module's own give the shared fit's operators."""
    patterns, _, _ = _patterns("dtm", method)
    shared = REGISTRY[method].fit(patterns, _nodes())
    basis = patterns.basis
    per_node = ScaledBasis(
        basis.exponents, basis.fields, np.broadcast_to(basis.reduction, (3, *basis.reduction.shape)).copy(),
        None, basis.free, basis.unscale,
    )  # fmt: skip
    nodes = BlockNodes(
        np.array([0, 1, 0]), np.array([0, 1, 0]), np.zeros((3, 2)), np.full(3, 40), np.ones(3, dtype=bool),
        range(3), None, 1e12, slice(0, 3),
    )  # fmt: skip
    block = PatternBlock(patterns.module, per_node, patterns.offsets, patterns.mask, patterns.kernel)
    fit = REGISTRY[method].fit_node_dependent(block, nodes, None)
    u, n_t, m, F = fit.operators.shape
    local = (fit.left @ fit.operators[nodes.pattern].reshape(3, n_t, m * F)).reshape(3, -1, m, F)
    assert fit.left.shape[-1] == REGISTRY[method].left_width(basis, m)
    for node, p in enumerate(nodes.pattern):
        want = shared.operators[p]
        assert np.abs(local[node] - want).max() <= 1e-9 * np.abs(want).max()


@pytest.mark.parametrize("method", ["ssph", "dtm1", "dtm2"])
def test_methods_without_node_dependent_fits_refuse_them(method):
    patterns, _, _ = _patterns("dtm", method)
    with pytest.raises(LocalSystemError, match=f"{method} does not support coordinate-dependent coefficients"):
        REGISTRY[method].fit_node_dependent(patterns, _nodes(), None)


def test_a_block_refuses_a_required_node_past_the_condition_limit_by_name():
    patterns, _, _ = _patterns("dtm", "dtm3")
    with pytest.raises(LocalSystemError, match=r"dtm3: the local system of node 1 at \[0.0, 0.0\]"):
        REGISTRY["dtm3"].fit(patterns, _nodes(max_condition=1.0))


@pytest.mark.parametrize("method", ["ssph", "dtm1", "dtm3", "dtm4"])
def test_scattered_blocks_write_their_operators_in_place_as_one_block_would(monkeypatch, method):
    """Jittered nodes share no pattern: the blocks after the first write their operators into their
    rows of one array (no concatenation), the same operators as one block's."""
    from dtmgen.runtime import local
    from dtmgen.runtime.solver import discretise

    whole = discretise("poisson2d", SolveOptions(method=method, order=2, spacing=0.25, jitter=0.2))
    monkeypatch.setattr(local, "CHUNK", 50)  # several blocks over the thread pool
    blocked = discretise("poisson2d", SolveOptions(method=method, order=2, spacing=0.25, jitter=0.2))
    N = whole.nodes.count
    assert N > 100 and len(blocked.fits.patterns) == N and blocked.fits.patterns.flags.c_contiguous
    assert np.array_equal(whole.fits.patterns, blocked.fits.patterns)
    assert np.array_equal(whole.fits.offset, blocked.fits.offset)
    assert np.array_equal(whole.fits.pattern, blocked.fits.pattern)


def test_the_known_part_in_threaded_batches_is_each_nodes_own_product(monkeypatch):
    # a grid's nodes in one pass: their offsets o_n = -G_p(n) K~ s_n in batches over the threads,
    # each node's product the same as in one batch, bit for bit
    from dtmgen.runtime.methods import base

    rng = np.random.default_rng(3)
    u, n_free, n_e, n_s, n = 7, 25, 35, 10, 1000
    G_u = rng.standard_normal((u, n_free, 1, n_e))
    known = rng.standard_normal((1, n_e, n_s))
    gather = rng.integers(0, u, n)
    sources = rng.standard_normal((n, n_s))
    whole = base.known_offset(G_u, known, gather, sources)  # one batch
    monkeypatch.setattr(base, "OFFSET_BATCH", 64)
    got = base.known_offset(G_u, known, gather, sources)  # 16 batches over the threads
    assert got.shape == (n, n_free) and np.array_equal(got, whole)
    expected = -np.einsum("nkfe,fes,ns->nk", G_u[gather], known, sources)
    assert np.allclose(got, expected, rtol=1e-13, atol=1e-13 * np.abs(expected).max())
