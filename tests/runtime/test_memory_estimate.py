"""The memory a solve needs is estimated before the node set is made; what cannot fit is refused
(exit status 2) naming the need, the machine's available memory and what to change
(dtmgen/runtime/memory.py)."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

import dtmgen
from dtmgen.cli import main
from dtmgen.codegen.cache import as_scene, cached_module
from dtmgen.options import OptionError, SolveOptions
from dtmgen.runtime import memory, solver
from dtmgen.runtime.memory import MemoryNeedError, available_memory, estimate_solve, neighbours_within
from dtmgen.runtime.neighbours import find_neighbours
from dtmgen.runtime.nodes import uniform_grid
from dtmgen.runtime.support import corner_count, full_ball_count

GIB = 2**30


@pytest.fixture
def sixteen_gib(monkeypatch):
    """A machine with 16 GiB available, and no node set ever made."""
    monkeypatch.setattr(memory, "available_memory", lambda: 16.0 * GIB)

    def made(*args, **kwargs):
        raise AssertionError("a node set was made before the memory was checked")

    monkeypatch.setattr(solver, "make_nodes", made)


@pytest.mark.parametrize(
    "argv, phrases",
    [
        (["poisson2d", "--method", "dtm3", "--nodes", "100000000"], ["9.967e+07 nodes", "fewer --nodes"]),
        (["bvp1d", "--method", "dtm3", "--spacing", "1e-9"], ["2e+09 nodes"]),
        (["poisson3d", "--method", "dtm4", "--spacing", "0.005"], ["8.121e+06 nodes with 57 neighbours"]),
        (
            ["poisson2d", "--method", "dtm4", "--spacing", "0.05", "--kernel", "wendland-c2", "--shape-d", "1000000"],
            ["1.466e+04 nodes with 1.466e+04 neighbours", "--shape-d"],
        ),
    ],
    ids=["nodes-1e8", "spacing-1e-9", "poisson3d-0.005", "shape-d-1e6"],
)
def test_what_cannot_fit_is_refused_before_any_array(argv, phrases, sixteen_gib, capsys):
    assert main(["solve", *argv]) == 2  # without a node set (sixteen_gib): refused before the work
    err = capsys.readouterr().err
    assert err.startswith("dtmgen: error: this solve needs about ") and "but the machine has 16 GiB available" in err
    for phrase in phrases:
        assert phrase in err, err


def test_the_estimate_is_named_when_only_it_does_not_fit(monkeypatch):
    scene = as_scene("poisson3d")
    # on the default supports the references need more than the solve (the nearest ones, less)
    options = SolveOptions(method="dtm4", order=4, spacing=0.125, estimate_support="default")
    module = cached_module(scene, 4)
    needs = estimate_solve(scene, options, module)
    between = (needs[0].bytes + max(n.bytes for n in needs)) / 2
    with pytest.raises(MemoryNeedError, match=r"reference solve\).*--no-estimate skips the estimate"):
        memory.check_solve_memory(scene, options, module, available=between)
    memory.check_solve_memory(
        scene, SolveOptions(method="dtm4", order=4, spacing=0.125, estimate=False), module, available=between
    )
    nearest = estimate_solve(scene, SolveOptions(method="dtm4", order=4, spacing=0.125), module)
    assert max(n.bytes for n in nearest[1:]) < nearest[0].bytes < max(n.bytes for n in needs[1:])
    assert issubclass(MemoryNeedError, OptionError)


@pytest.mark.parametrize(
    "scene, options",
    [
        ("poisson2d", {"method": "dtm4", "order": 2, "nodes": 5000}),
        ("poisson2d", {"method": "dtm3", "order": 4, "spacing": 0.125, "jitter": 0.2}),
        ("poisson3d", {"method": "dtm4", "order": 2, "spacing": 0.125}),
        ("kirsch", {"method": "dtm4", "order": 2, "spacing": 0.125}),
        ("plate", {"method": "ssph", "order": 2, "spacing": 1 / 30}),
        ("bvp1d", {"method": "dtm3", "order": 6, "nodes": 5000}),
    ],
)
def test_the_estimate_is_a_lower_bound_of_the_traced_peak(scene, options):
    o = SolveOptions(**options)
    need = max(
        estimate_solve(
            as_scene(scene),
            o,
            cached_module(scene, o.order, None, o.family or ("ssph" if o.method == "ssph" else "dtm")),
        ),
        key=lambda n: n.bytes,
    )
    dtmgen.solve(scene, o)  # generated modules and kernels cached
    tracemalloc.start()
    try:
        dtmgen.solve(scene, o)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert need.bytes <= peak <= 6 * need.bytes, (need.bytes / 2**20, peak / 2**20)


def test_the_neighbour_count_is_the_grids():
    nodes = uniform_grid(as_scene("poisson2d"), spacing=0.25)
    radius = 4 * 0.25
    nb = find_neighbours(nodes.points, radius, nodes.lattice)
    assert neighbours_within(radius, np.array([0.25, 0.25])) == int(nb.mask.sum(axis=1).max())


def test_support_counts_of_huge_radii_need_no_grid_of_candidates():
    assert full_ball_count(1e6, 2) > 3e12 and corner_count(1e6, 2) > 7e11  # pi r^2 (was a 29 TiB grid)
    assert full_ball_count(4, 2) == 49 and corner_count(4, 2) == 17  # small radii are still counted


def test_the_machine_says_what_it_has():
    available = available_memory()
    assert available is None or 0 < available < 2**60


@pytest.mark.parametrize("scene, built", [("poisson2d", True), ("biharmonic2d", False), ("kirsch", False)])
def test_references_hold_the_default_supports_unless_a_box_grid_builds_the_nearest(scene, built):
    """A box's tensor grid builds its references' nearest supports from the stencil (nothing wider
    held); fictitious nodes (a fourth-order equation) or a curved part take the grid off its
    lattice, and the default supports are searched and held as with estimate_support="default"."""
    order = 4
    module = cached_module(scene, order)
    nearest, default = (
        estimate_solve(
            as_scene(scene), SolveOptions(method="dtm4", order=order, spacing=0.05, estimate_support=s), module
        )
        for s in ("nearest", "default")
    )
    for near, whole in zip(nearest[1:], default[1:], strict=True):
        if built:
            assert near.parts["supports"] < whole.parts["supports"]
        else:
            assert near.parts["supports"] == whole.parts["supports"]
