"""The local fits, the consistency self-check and the assembly run in batches of patterns, so a 3D
solve's temporaries stay a small multiple of 8 MiB instead of several times its operators, with the
same results bit for bit (runtime/local_algebra.py, ``PATTERN_BATCH_ELEMENTS``; benchmarks/perf/memory_3d.py);
the least-squares fits' batches run over the threads."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from dtmgen import SolveOptions
from dtmgen.runtime import discretise, local_algebra, solve


@pytest.mark.parametrize(
    "scene, method, order, spacing",
    [
        ("poisson3d", "dtm4", 2, 0.25),
        ("poisson3d", "dtm3", 2, 0.25),
        ("poisson3d", "ssph", 2, 0.25),
        ("poisson3d", "dtm1", 2, 0.25),
        ("diffusion3d", "dtm4", 2, 0.25),
        ("diffusion3d", "dtm3", 2, 0.25),
        ("plate", "dtm4", 2, 1 / 15),
        ("kirsch", "dtm4", 2, 0.5),
        # a spacing that varies: each node its own pattern and kernel scale, the scales batched with it
        ("lshape", "dtm4", 4, "0.02 + 0.1*sqrt((x - 1)^2 + (y - 1)^2)"),
        ("lshape", "dtm3", 4, "0.02 + 0.1*sqrt((x - 1)^2 + (y - 1)^2)"),
        ("lshape", "ssph", 4, "0.02 + 0.1*sqrt((x - 1)^2 + (y - 1)^2)"),
    ],
)
def test_batches_give_the_same_bits(scene, method, order, spacing, monkeypatch):
    whole = solve(scene, SolveOptions(method=method, order=order, spacing=spacing))
    monkeypatch.setattr(local_algebra, "PATTERN_BATCH_ELEMENTS", 500)  # a few patterns a batch: many batches
    batched = solve(scene, SolveOptions(method=method, order=order, spacing=spacing))
    assert np.array_equal(whole.values, batched.values)
    assert np.array_equal(whole.coefficients, batched.coefficients)
    assert whole.extra["consistency_error"] == batched.extra["consistency_error"]


def test_batches_cover_every_pattern_once():
    for count, per in ((0, 10), (1, 10**9), (1000, 1), (1000, 3000), (7, 1 << 20)):
        slices = local_algebra.pattern_batches(count, per)
        covered = np.concatenate([np.arange(count)[s] for s in slices]) if slices else np.array([], int)
        assert np.array_equal(covered, np.arange(count))


def test_a_3d_discretisation_peaks_near_what_its_fits_hold():
    """poisson3d at 729 nodes, dtm4 order 4 at rho 4: 257 neighbours each, no two nodes sharing a
    pattern. Its fits hold 36 MiB; one batch of every pattern peaked at 7.6 times that."""
    options = SolveOptions(method="dtm4", order=4, spacing=0.125, rho=4.0)
    discretise("poisson3d", options)  # modules and kernels cached
    tracemalloc.start()
    try:
        d = discretise("poisson3d", options)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    held = d.fits.patterns.nbytes
    assert len(d.fits.patterns) == 729 and d.fits.patterns.shape[2] == 257
    assert peak < 3.0 * held, (peak / 2**20, held / 2**20)


@pytest.mark.parametrize("method", ["dtm3", "dtm4", "ssph"])
def test_batches_of_nodes_with_their_own_spacing_give_the_same_bits(method, monkeypatch):
    """A varying spacing gives each node its kernel in its own units: a batch keeps its nodes' spacings."""
    options = dict(method=method, order=2, spacing="0.08 + 0.1*x")
    whole = solve("poisson2d", SolveOptions(**options))
    monkeypatch.setattr(local_algebra, "PATTERN_BATCH_ELEMENTS", 500)
    batched = solve("poisson2d", SolveOptions(**options))
    assert np.array_equal(whole.values, batched.values)
    assert whole.l2_error_percent < 3.0  # order 2 on poisson2d at spacings 0.08-0.48
