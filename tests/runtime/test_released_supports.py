"""A large solve on a tensor grid lets go of its supports during the global solve and finds them
again after it (dtmgen/runtime/memory.py, ``supports_released``): nothing holds them while the
system is solved, and what reads them afterwards (the fitted coefficients, ``result.at``, the
error estimate's reuse, the consistency check) gives what a solve that kept them gives."""

from __future__ import annotations

import gc

import numpy as np
import pytest

import dtmgen
from dtmgen import SolveOptions
from dtmgen.runtime import memory, solver
from dtmgen.runtime.neighbours import Neighbourhood

OPTIONS = SolveOptions(method="dtm3", order=2, spacing=0.25, solver="amg")  # 629 nodes, the AMG path


def _solve(monkeypatch, release_from: int, options: SolveOptions = OPTIONS):
    """``dtmgen.solve`` of poisson2d with supports released from ``release_from`` nodes, and the
    supports alive (of the solve's node count) while its global system was solved."""
    monkeypatch.setattr(memory, "RELEASE_SUPPORTS_FROM", release_from)
    alive: list[int] = []
    solve_linear = solver.solve_linear

    def watched(matrix, *args, **kwargs):
        gc.collect()
        n = matrix.shape[0]
        alive.append(sum(isinstance(o, Neighbourhood) and len(o.index) == n for o in gc.get_objects()))
        return solve_linear(matrix, *args, **kwargs)

    monkeypatch.setattr(solver, "solve_linear", watched)
    result = dtmgen.solve("poisson2d", options)
    monkeypatch.setattr(solver, "solve_linear", solve_linear)
    return result, alive


def test_a_large_grid_solve_holds_no_supports_during_its_global_solve(monkeypatch):
    kept, alive_kept = _solve(monkeypatch, 10**9)
    released, alive_released = _solve(monkeypatch, 100)
    assert alive_kept[0] >= 1  # the check sees supports where they are kept ...
    assert alive_released[0] == 0  # ... and none where they are released
    assert kept.nodes.count == released.nodes.count == 629


@pytest.mark.parametrize("method", ["dtm3", "dtm4"])
def test_what_reads_the_supports_after_the_solve_is_as_if_they_were_kept(monkeypatch, method):
    options = SolveOptions(method=method, order=2, spacing=0.25, solver="amg")
    kept, _ = _solve(monkeypatch, 10**9, options)
    released, alive = _solve(monkeypatch, 100, options)
    assert alive == [0] * len(alive) and len(alive) >= 1
    np.testing.assert_array_equal(released.values, kept.values)
    np.testing.assert_array_equal(released.coefficients, kept.coefficients)  # the index found again
    assert released.l2_error_percent == kept.l2_error_percent
    assert released.extra["consistency_error"] == kept.extra["consistency_error"]
    assert released.extra["estimated_error_percent"] == kept.extra["estimated_error_percent"]  # the reuse
    assert released.extra["estimated_error_percent"] is not None
    points = [[0.31, 0.52], [3.9, 8.1]]
    assert released.at(points) == kept.at(points)
    np.testing.assert_array_equal(released.evaluate(np.array(points), (1, 0)), kept.evaluate(np.array(points), (1, 0)))


def test_scattered_nodes_and_small_solves_keep_their_supports(monkeypatch):
    monkeypatch.setattr(memory, "RELEASE_SUPPORTS_FROM", 100)
    jittered = SolveOptions(method="dtm3", order=2, spacing=0.25, jitter=0.2, solver="amg", estimate=False)
    _, alive = _solve(monkeypatch, 100, jittered)
    assert alive[0] >= 1  # no lattice: a KD-tree search again would cost more than the memory is worth
    _, alive = _solve(monkeypatch, 630, OPTIONS)
    assert alive[0] >= 1  # below the threshold
