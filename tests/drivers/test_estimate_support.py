"""The error estimate's references on the nearest supports (dtmgen/drivers/estimate.py,
``nearest_supports``): what the supports are, the fallback to the default supports where a fit is
refused, and that the estimate keeps its effectivity (the Kirsch plate at spacing 0.25, where
one reference agrees with the solve by chance, and manufactured solutions)."""

from dataclasses import replace

import numpy as np
import pytest

import dtmgen
from dtmgen import SolveOptions
from dtmgen.drivers import estimate as estimate_module
from dtmgen.drivers import estimate_supports
from dtmgen.drivers.estimate import LARGE_ERROR_PERCENT, estimate_error, nearest_supports, reference_options
from dtmgen.options import OptionError
from dtmgen.runtime import solver as solver_module
from dtmgen.runtime.solver import prepare, solve


def _setup(scene, order, **options):
    result = solve(scene, SolveOptions(method="dtm4", order=2, **options))
    reference = reference_options(SolveOptions(**result.extra["options"]), "dtm4", order)
    return prepare(result.scene, reference, nodes=result.nodes)


def _distances(setup, nb):
    points = setup.nodes.points
    offsets = points[nb.index] - points[:, None, :]
    return np.where(nb.mask, np.linalg.norm(offsets, axis=2), np.inf)


@pytest.mark.parametrize(
    "scene, order, spacing", [("poisson2d", 6, 0.125), ("poisson3d", 6, 0.25), ("kirsch", 5, 0.25)]
)
def test_the_nearest_supports_are_each_nodes_nearest_neighbours_with_whole_rings(scene, order, spacing):
    setup = _setup(scene, order, spacing=spacing)
    module = setup.module
    keep = int(np.ceil(2.0 * len(module.FREE) / len(module.FIELDS)))
    whole, near = setup.neighbours, nearest_supports(setup, 2.0)
    assert near.width < whole.width and near.radius == whole.radius
    assert (near.index[:, 0] == np.arange(len(near.index))).all()  # the node itself first
    # as many as asked for, or all a node has; and a subset of the node's default support
    assert (near.count == np.where(whole.count >= keep, np.maximum(near.count, keep), whole.count)).all()
    assert (near.count >= np.minimum(whole.count, keep)).all()
    for i in range(0, len(near.index), 7):
        assert set(near.index[i][near.mask[i]]) <= set(whole.index[i][whole.mask[i]])
    # the nearest: every dropped neighbour is strictly farther than every kept one (rings kept whole)
    kept, all_ = _distances(setup, near), _distances(setup, whole)
    farthest = np.where(near.mask, kept, -np.inf).max(axis=1)
    dropped = all_.copy()
    for i in range(len(near.index)):  # mark the kept ones
        dropped[i, np.isin(whole.index[i], near.index[i][near.mask[i]])] = np.inf
    assert (dropped.min(axis=1) > farthest * (1 + 1e-9)).all()
    # padding is the node itself, as find_neighbours pads
    assert (np.where(near.mask, 0, near.index - np.arange(len(near.index))[:, None]) == 0).all()


@pytest.mark.parametrize(
    "scene, order, options",
    [
        ("poisson2d", 6, dict(spacing=0.125)),
        ("poisson2d", 5, dict(spacing=0.25)),
        ("poisson3d", 6, dict(spacing=0.125)),  # 9^3: the brief's 3D case
        ("poisson3d", 5, dict(spacing=0.25)),  # 5^3: no node has the whole stencil
        ("diffusion2d", 6, dict(spacing=0.0625)),
        ("poisson2d", 6, dict(nodes=700)),  # unequal steps along x and y
    ],
)
def test_a_lattices_nearest_supports_are_the_cut_of_its_default_supports(scene, order, options):
    """nearest_on_lattice builds, class by class, what nearest_supports cuts from the default
    supports node by node: the same index and mask arrays."""
    setup = _setup(scene, order, **options)
    assert setup.nodes.lattice is not None
    keep = estimate_supports.nearest_count(setup.module, 2.0)
    built = estimate_supports.nearest_on_lattice(setup.nodes, setup.neighbours.radius, keep)
    cut = nearest_supports(setup, 2.0)
    assert built is not None and cut is not setup.neighbours
    np.testing.assert_array_equal(built.index, cut.index)
    np.testing.assert_array_equal(built.mask, cut.mask)
    assert built.radius == cut.radius and built.index.dtype == cut.index.dtype
    alone = estimate_supports.nearest_on_lattice(setup.nodes, setup.neighbours.radius, keep, ~setup.required)
    lean = estimate_supports.supports_rows_use(cut, setup.required)
    np.testing.assert_array_equal(alone.index, lean.index)
    np.testing.assert_array_equal(alone.mask, lean.mask)
    for supports in (built, alone, estimate_supports.supports_rows_use(setup.neighbours, setup.required)):
        _classes_hold(supports)
    # the radius is the farthest kept neighbour's: every kept one within it, one of them at it
    for supports in (built, alone):
        distances = _distances(setup, supports)[supports.mask]
        assert distances.max() <= supports.radius * (1 + 1e-12) and distances.max() >= supports.radius * (1 - 1e-12)
    assert alone.radius <= built.radius
    # these grids' rings are apart in the stencil's order: one cut per mirror class, the same rows as
    # each class cut on its own
    lattice, positions = setup.nodes.lattice, setup.nodes.lattice.positions()
    r = setup.neighbours.radius * (1 + 1e-9)
    stencil = estimate_supports.lattice_stencil(lattice.steps, r, lattice.counts)
    physical = stencil * np.asarray(lattice.steps)
    lengths = np.einsum("sd,sd->s", physical, physical)
    mirrored = estimate_supports._mirror_rows(lattice, positions, stencil, lengths, keep, None)
    own = estimate_supports._class_rows(lattice, positions, r, lengths, keep)
    assert mirrored is not None and own is not None
    _same_class_rows(mirrored, own)


def _same_class_rows(mirrored, own) -> None:
    """The two class tables of nearest_on_lattice give every node the same row and the same radius."""
    (flat_a, mask_a, class_a, _, far_a), (flat_b, mask_b, class_b, _, far_b) = mirrored, own
    np.testing.assert_array_equal(flat_a[class_a], flat_b[class_b])
    np.testing.assert_array_equal(mask_a[class_a], mask_b[class_b])
    assert far_a == far_b


def test_the_mirror_classes_cut_each_class_once_and_fall_back_where_rings_are_close():
    """A 9^3 grid at order 6 has 729 support classes (every node within the stencil's reach of a
    face), 35 up to mirror images (20 among the 343 nodes with a fit); where two rings of the
    stencil lie within RING_QUANTUM of each other (steps 1 and 1.0002) the cut depends on the
    stencil's order, and each class is cut on its own."""
    setup = _setup("poisson3d", 6, spacing=0.125)
    lattice = setup.nodes.lattice
    keep = estimate_supports.nearest_count(setup.module, 2.0)
    r = setup.neighbours.radius * (1 + 1e-9)
    stencil = estimate_supports.lattice_stencil(lattice.steps, r, lattice.counts)
    physical = stencil * np.asarray(lattice.steps)
    lengths = np.einsum("sd,sd->s", physical, physical)
    cuts = []
    real = estimate_supports._ring_cut_classes
    estimate_supports._ring_cut_classes = lambda valid, *a: cuts.append(len(valid)) or real(valid, *a)
    try:
        rows = estimate_supports._mirror_rows(lattice, lattice.positions(), stencil, lengths, keep, setup.required)
    finally:
        estimate_supports._ring_cut_classes = real
    assert rows is not None and cuts == [35]
    flat, mask, node_class, _, _ = rows
    assert len(flat) == 729 and len(np.unique(node_class)) == 729
    assert np.count_nonzero(mask[:, 0]) == 343  # the rows of the classes with a fit, the others left to padding
    # close rings: steps whose squared lengths 1 and 1.0002^2 differ by less than RING_QUANTUM
    skewed = replace(lattice, steps=(lattice.steps[0], lattice.steps[1] * 1.0002, lattice.steps[2]))
    stencil = estimate_supports.lattice_stencil(skewed.steps, r, skewed.counts)
    physical = stencil * np.asarray(skewed.steps)
    lengths = np.einsum("sd,sd->s", physical, physical)
    assert estimate_supports._mirror_rows(skewed, skewed.positions(), stencil, lengths, keep, None) is None
    assert estimate_supports._class_rows(skewed, skewed.positions(), r, lengths, keep) is not None


def test_the_references_fits_find_their_patterns_from_index_differences(monkeypatch):
    """On the 9^3 grid the order 6 reference's default stencil reaches five steps, more than half
    way across the nine nodes, but its nearest supports reach less than four: with their radius
    the fits' patterns come from the index differences (runtime/local.py), no offsets per node."""
    from dtmgen.runtime import local

    taken = []
    real = local.lattice_patterns_apply
    monkeypatch.setattr(local, "lattice_patterns_apply", lambda *a: taken.append(real(*a)) or taken[-1])
    result = solve("poisson3d", SolveOptions(method="dtm4", order=4, spacing=0.125), keep_solver=True)
    reuse, options = result.extra.pop("_reuse"), SolveOptions(**result.extra["options"])
    taken.clear()
    estimate_error(result, options, reuse)
    assert taken == [True, True]  # orders 6 and 5


def _classes_hold(supports) -> None:
    """Every node of a support class has its class's row of index differences (padding apart)."""
    assert supports.classes is not None and supports.classes.shape == (len(supports.index),)
    rows = supports.index.astype(np.int64) - np.arange(len(supports.index))[:, None]
    rows[~supports.mask] = -(2**40)
    for c in np.unique(supports.classes):
        members = rows[supports.classes == c]
        np.testing.assert_array_equal(members, np.broadcast_to(members[0], members.shape))


def test_nodes_off_a_lattice_or_supports_kept_whole_are_searched():
    scattered = _setup("kirsch", 5, spacing=0.25)
    assert estimate_supports.nearest_on_lattice(scattered.nodes, scattered.neighbours.radius, 20) is None
    grid = _setup("poisson2d", 6, spacing=0.25)
    width = grid.neighbours.width
    assert estimate_supports.nearest_on_lattice(grid.nodes, grid.neighbours.radius, width) is None  # all of them


def test_the_references_on_a_lattice_take_the_built_supports(monkeypatch):
    """The estimate's references on a grid prepare with the lattice's nearest supports, so no
    default support is searched (the solve's own supports aside), and the estimate is the one on
    the cut supports, bit for bit."""
    searched = []
    real = solver_module.find_neighbours
    monkeypatch.setattr(solver_module, "find_neighbours", lambda *a, **k: searched.append(a[1]) or real(*a, **k))
    result = solve("poisson3d", SolveOptions(method="dtm4", order=4, spacing=0.125), keep_solver=True)
    reuse, options = result.extra.pop("_reuse"), SolveOptions(**result.extra["options"])
    searched.clear()
    built = estimate_error(result, options, reuse)
    assert searched == []
    monkeypatch.setattr(estimate_module, "nearest_on_lattice", lambda *a: None)  # cut from the searched ones
    cut = estimate_error(result, options, reuse)
    assert len(searched) == 2
    assert built.percent == cut.percent and built.by_order == cut.by_order
    np.testing.assert_array_equal(built.nodes, cut.nodes)


def _estimates(scene, **options):
    result = solve(scene, SolveOptions(method="dtm4", order=4, **options), keep_solver=True)
    reuse = result.extra.pop("_reuse")
    options = SolveOptions(**result.extra["options"])
    return result, options, reuse, estimate_error(result, options, reuse, support="default")


def test_a_fit_refused_for_its_conditioning_on_the_nearest_supports_climbs_the_ladder(monkeypatch):
    """poisson3d's order 5 at 1.5 neighbour values per unknown: a fit above the condition limit, so
    that reference is fitted on the next step of the default ladder, whole, as a solve's would be."""
    result, options, reuse, default = _estimates("poisson3d", spacing=0.25)
    near = estimate_error(result, options, reuse)
    assert [near.stages[k]["support"] for k in (5, 6)] == ["nearest", "nearest"]
    monkeypatch.setattr(estimate_module, "NEAREST_PER_UNKNOWN", 1.5)
    wider = estimate_error(result, options, reuse)
    assert [wider.stages[k]["support"] for k in (5, 6)] == ["wider", "nearest"]
    assert wider.percent == pytest.approx(default.percent, rel=0.01)  # 0.001913 % against 0.001914 %


def test_supports_too_small_for_the_unknowns_fall_back_to_the_default_supports(monkeypatch):
    result, options, reuse, default = _estimates("poisson2d", spacing=0.25)
    monkeypatch.setattr(estimate_module, "NEAREST_PER_UNKNOWN", 0.5)  # fewer neighbour values than unknowns
    fallen_back = estimate_error(result, options, reuse)
    assert [fallen_back.stages[k]["support"] for k in (5, 6)] == ["default", "default"]
    assert fallen_back.percent == pytest.approx(default.percent, rel=1e-9)
    assert fallen_back.order == default.order


@pytest.mark.slow
def test_kirsch_at_spacing_one_quarter_is_still_caught():
    """Orders 4, 5, 6 give 5.8, 22, 6.6 %: the order 6 reference alone agrees with the solve by
    chance; the estimate (with order 5's) stays above the true error and warns."""
    result = dtmgen.solve("kirsch", SolveOptions(method="dtm4", order=4, spacing=0.25))
    estimated, true = result.extra["estimated_error_percent"], result.l2_error_percent
    assert estimated > true and estimated > LARGE_ERROR_PERCENT
    assert any("estimated error" in w for w in result.extra["warnings"])
    by_order = result.extra["estimate"]["percent_by_order"]
    assert by_order["6"] < true < by_order["5"]  # the second reference is what catches it


@pytest.mark.parametrize(
    "scene, method, order, spacing, band",
    [
        ("poisson2d", "dtm4", 4, 0.25, (0.95, 1.1)),  # 1.01 on the default supports
        ("poisson2d", "dtm3", 2, 0.25, (0.95, 1.1)),  # 1.01
        ("poisson3d", "dtm4", 2, 0.25, (0.95, 1.1)),  # 1.02
        ("graded_plate", "dtm4", 4, 1 / 8, (1.5, 4.0)),  # 2.77: variable coefficients, a system
    ],
)
def test_the_estimate_on_the_nearest_supports_keeps_its_effectivity(scene, method, order, spacing, band):
    result = dtmgen.solve(scene, SolveOptions(method=method, order=order, spacing=spacing))
    ratio = result.extra["estimated_error_percent"] / result.l2_error_percent
    assert band[0] <= ratio <= band[1], ratio


def test_the_nearest_supports_are_smaller_and_the_default_stays_whole():
    result = solve("poisson3d", SolveOptions(method="dtm4", order=4, spacing=0.25), keep_solver=True)
    reuse = result.extra.pop("_reuse")
    options = SolveOptions(**result.extra["options"])
    near = estimate_error(result, options, reuse)
    whole = estimate_error(result, options, reuse, support="default")
    assert near.percent == pytest.approx(whole.percent, rel=0.05)
    assert {stage["support"] for stage in near.stages.values()} == {"nearest"}  # both references
    assert {stage["support"] for stage in whole.stages.values()} == {"default"} and len(whole.stages) == 2
    with pytest.raises(ValueError, match="nearest, default"):
        estimate_error(result, options, reuse, support="smallest")
    with pytest.raises(OptionError, match="estimate_support"):
        replace(options, estimate_support="smallest")


def test_the_mirror_classes_rows_are_each_classs_own_on_random_grids():
    """On random 1D-3D grids (equal and unequal steps, grids narrower than the stencil, a random
    share of nodes without a fit), wherever the mirror classes apply their rows are those of each
    class cut on its own, node by node, at the same width; the rings' check refuses some unequal
    steps and none of the equal ones."""
    from dtmgen.runtime.nodes.grid import Lattice

    rng = np.random.default_rng(5)
    compared = refused = 0
    for _ in range(150):
        dim = int(rng.integers(1, 4))
        counts = tuple(int(c) for c in rng.integers(3, 12, dim))
        equal = rng.random() < 0.5
        steps = (float(rng.choice([0.1, 0.125, 1 / 7])),) * dim if equal else tuple(rng.uniform(0.05, 0.2, dim))
        lattice = Lattice((0.0,) * dim, steps, counts)
        r = float(rng.uniform(1.2, 5.5)) * min(steps) * (1 + 1e-9)
        stencil = estimate_supports.lattice_stencil(lattice.steps, r, lattice.counts)
        if len(stencil) < 3:
            continue
        keep = int(rng.integers(2, len(stencil)))
        physical = stencil * np.asarray(steps)
        lengths = np.einsum("sd,sd->s", physical, physical)
        positions = lattice.positions()
        need = rng.random(lattice.count) < 0.7 if rng.random() < 0.5 else None
        mirrored = estimate_supports._mirror_rows(lattice, positions, stencil, lengths, keep, need)
        own = estimate_supports._class_rows(lattice, positions, r, lengths, keep)
        if own is None:  # the whole supports: the mirror classes say so too
            assert mirrored is None
            continue
        if mirrored is None:
            assert not equal  # only rings of unequal steps come too close
            refused += 1
            continue
        (flat_a, mask_a, class_a, _, far_a), (flat_b, mask_b, class_b, _, far_b) = mirrored, own
        rows = np.arange(lattice.count) if need is None else np.flatnonzero(need)
        assert flat_a.shape[1] == flat_b.shape[1]
        np.testing.assert_array_equal(flat_a[class_a[rows]], flat_b[class_b[rows]])
        np.testing.assert_array_equal(mask_a[class_a[rows]], mask_b[class_b[rows]])
        assert far_a == far_b if need is None else far_a <= far_b
        compared += 1
    assert compared > 60 and refused > 0
