"""Mirror-image neighbour patterns share one least-squares fit (dtmgen/runtime/symmetry.py): the
group, the admissible elements a PDE leaves, the classes of a block's patterns, and the mapped
operators against fits made at each pattern's own offsets."""

from __future__ import annotations

import numpy as np
import pytest

from dtmgen import SolveOptions
from dtmgen.runtime import discretise, solve
from dtmgen.runtime import symmetry as sym
from dtmgen.runtime.kernels import Kernel
from dtmgen.runtime.methods import least_squares
from dtmgen.scene import scene_from_toml


def _fitted(monkeypatch) -> list[int]:
    """Counts the patterns the least-squares fits factor (a list holding one running total)."""
    count = [0]
    fit = least_squares.least_squares_patterns

    def counted(patterns, **kwargs):
        count[0] += patterns.count
        return fit(patterns, **kwargs)

    monkeypatch.setattr(least_squares, "least_squares_patterns", counted)
    return count


def test_the_group_has_every_signed_permutation_once():
    for dim, size in ((1, 2), (2, 8), (3, 48)):
        perm, signs = sym.signed_permutations(dim)
        assert len(perm) == size and np.array_equal(perm[0], np.arange(dim)) and np.all(signs[0] == 1)
        mats = sym._matrices(perm, signs)
        assert len({m.tobytes() for m in mats}) == size
        assert all(np.array_equal(m.T @ m, np.eye(dim)) for m in mats)


def _grid_scene(equation: str) -> object:
    return scene_from_toml(
        f"""
name = "mirror"
coordinates = ["x", "y"]
fields = ["u"]
equations = ["{equation}"]
[domain]
kind = "box"
bounds = [[0, 2], [0, 2]]
[[boundary]]
where = "all"
kind = "dirichlet"
field = "u"
value = "exp(x/2)*cos(y)"
[exact]
u = "exp(x/2)*cos(y)"
"""
    )


def _elements(symmetries) -> set[tuple]:
    if symmetries is None:
        return set()
    return {(tuple(p), tuple(s)) for p, s in zip(symmetries.perm.tolist(), symmetries.signs.tolist(), strict=True)}


Y_FLIP = {((0, 1), (1, 1)), ((0, 1), (1, -1))}
FLIPS = {((0, 1), (1, 1)), ((0, 1), (-1, 1)), ((0, 1), (1, -1)), ((0, 1), (-1, -1))}


@pytest.mark.parametrize(
    ("equation", "expected"),
    [
        # isotropic: all eight
        ("diff(u, x, 2) + diff(u, y, 2) = -3/4*exp(x/2)*cos(y)", 8),
        # anisotropic coefficients break x <-> y: the four sign flips
        ("diff(u, x, 2) + 2*diff(u, y, 2) = -7/4*exp(x/2)*cos(y)", FLIPS),
        # an advection term u_x breaks x -> -x (and with the anisotropy, every swap): y -> -y only
        (
            "diff(u, x, 2) + 2*diff(u, y, 2) - 2*diff(u, x) = -11/4*exp(x/2)*cos(y)",
            {((0, 1), (1, 1)), ((0, 1), (1, -1))},
        ),
        # advection along both axes as well: nothing but the identity
        (
            "diff(u, x, 2) + 2*diff(u, y, 2) - 2*diff(u, x) + diff(u, y) = -11/4*exp(x/2)*cos(y) - exp(x/2)*sin(y)",
            set(),
        ),
    ],
)
def test_the_pde_decides_which_mirrors_are_admissible(monkeypatch, equation, expected):
    scene = _grid_scene(equation)
    options = dict(method="dtm4", order=4, spacing=0.125)
    d = discretise(scene, SolveOptions(**options))
    found = _elements(sym.basis_symmetries(d.basis, d.kernel))
    assert (len(found) == expected) if isinstance(expected, int) else (found == expected)
    assert sym.basis_symmetries(d.basis, lambda offsets, derivative=None: 1.0) is None  # not a radial kernel
    fitted = _fitted(monkeypatch)
    shared = solve(scene, SolveOptions(**options))
    with_mirrors = fitted[0]
    fitted[0] = 0
    alone = solve(scene, SolveOptions(share_mirrors=False, **options))
    if not found:  # nothing admissible: today's fits, bit for bit
        assert with_mirrors == fitted[0]
        assert np.array_equal(shared.values, alone.values)
    else:
        assert with_mirrors < fitted[0]
        assert np.abs(shared.values - alone.values).max() <= 1e-12 * np.abs(alone.values).max()
    assert shared.l2_error_percent == pytest.approx(alone.l2_error_percent, rel=1e-9)


CASES = [  # scene, options, whether the solutions are compared (the plate's sit at its round-off floor)
    ("poisson2d", dict(method="dtm4", order=6, rho=5.0, spacing=0.25), True),
    ("poisson2d", dict(method="ssph", order=4, rho=5.0, spacing=0.25), True),
    ("poisson3d", dict(method="dtm4", order=4, spacing=1 / 8), True),
    ("poisson3d", dict(method="ssph", order=2, spacing=1 / 8), True),
    (
        "kirsch",
        dict(method="dtm4", order=4, spacing=0.25),
        True,
    ),  # a system on a lattice-filled domain: (x, y) -> (-x, -y) keeps Navier's
    ("plate", dict(method="dtm4", order=4, spacing=0.05), False),
    ("plate", dict(method="ssph", order=2, spacing=0.05), False),  # the full basis: all eight
]


@pytest.mark.parametrize(("scene", "options", "compare"), CASES, ids=[f"{c[0]}-{c[1]['method']}" for c in CASES])
def test_mapped_operators_equal_fits_at_the_patterns_own_offsets(monkeypatch, scene, options, compare):
    fitted = _fitted(monkeypatch)
    shared = discretise(scene, SolveOptions(**options))
    with_mirrors = fitted[0]
    fitted[0] = 0
    alone = discretise(scene, SolveOptions(share_mirrors=False, **options))
    assert with_mirrors < fitted[0] == len(alone.fits.patterns)
    assert len(shared.fits.patterns) == len(alone.fits.patterns)  # every distinct pattern keeps its operator
    # equal to the fits' rounding: two backward-stable fits of one least-squares problem agree to
    # about eps cond (1e-13 relative at the interior's condition numbers, more at a corner's)
    condition = np.ones(len(alone.fits.patterns))
    condition[alone.fits.pattern] = alone.fits.condition
    tolerance = 128 * np.finfo(float).eps * np.maximum(1.0, condition)
    H, H0 = shared.fits.patterns, alone.fits.patterns
    scale = np.abs(H0).reshape(len(H0), -1).max(axis=1)
    assert np.all(np.abs(H - H0).reshape(len(H0), -1).max(axis=1) <= tolerance * scale)
    o, o0 = shared.fits.offset, alone.fits.offset
    node_tolerance = 128 * np.finfo(float).eps * np.maximum(1.0, alone.fits.condition)
    assert np.all(np.abs(o - o0).max(axis=1) <= node_tolerance * max(np.abs(o0).max(), 1e-300))
    # the 1-norm condition of R depends on the order of its columns, which a mirror permutes: two
    # designs with one 2-norm condition have 1-norm ones within k^2 of each other (k unknowns)
    k = alone.fits.offset.shape[1]
    ratio = shared.fits.condition / alone.fits.condition
    assert np.all((ratio >= 1 / k**2) & (ratio <= k**2)), (ratio.min(), ratio.max())
    if compare:
        a = solve(scene, SolveOptions(**options)).values
        b = solve(scene, SolveOptions(share_mirrors=False, **options)).values
        assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max()


def test_a_system_keeps_only_the_point_reflection_with_the_reduced_basis():
    # Navier's equations couple u and v through v_xy, u_xy: a mirror x -> -x would have to flip u
    # too, which per-field maps do not; (x, y) -> (-x, -y) keeps them. The full basis keeps all.
    d = discretise("plate", SolveOptions(method="dtm4", order=4, spacing=0.05))
    assert _elements(sym.basis_symmetries(d.basis, d.kernel)) == {((0, 1), (1, 1)), ((0, 1), (-1, -1))}
    d = discretise("plate", SolveOptions(method="ssph", order=2, spacing=0.05))
    assert len(_elements(sym.basis_symmetries(d.basis, d.kernel))) == 8


def _images(rng, m: int, dim: int):
    """A pattern of ``m`` offsets with no symmetry of its own, and all its images, shuffled."""
    base = rng.integers(-6, 7, size=(m, dim)) / 4.0
    base[0] = 0.0
    perm, signs = sym.signed_permutations(dim)
    images = np.stack([base[:, p] * s for p, s in zip(perm, signs, strict=True)])
    order = np.stack([np.concatenate([[0], 1 + rng.permutation(m - 1)]) for _ in images])
    return np.take_along_axis(images, order[:, :, None], axis=1)


@pytest.mark.parametrize("dim", [2, 3])
def test_pattern_classes_map_each_image_onto_its_canonical_pattern(dim):
    rng = np.random.default_rng(3)
    one, two = _images(rng, 12, dim), _images(rng, 12, dim)
    offsets = np.concatenate([one, two])
    mask = np.ones(offsets.shape[:2])
    mask[-1, -3:] = 0.0  # a padded pattern of its own
    offsets[-1, -3:] = 0.0
    perm, signs = sym.signed_permutations(dim)
    group = sym.Symmetries(perm, signs, *(np.zeros((len(perm), 1), dtype=np.int64),) * 4, _compose(perm, signs))
    classes = sym.pattern_classes(offsets, mask, group)
    assert np.array_equal(classes.of[: len(one)], np.zeros(len(one)))
    assert len(set(classes.of[len(one) : -1])) == 1 and classes.of[-1] not in classes.of[:-1]
    assert len(classes.offsets) == 3
    for p in range(len(offsets)):  # X_p[j] = S C[pi(j)], exactly, at the neighbours
        e, c = classes.element[p], classes.of[p]
        image = classes.offsets[c][classes.neighbours[p]][:, perm[e]] * signs[e]
        at = mask[p] != 0
        assert np.array_equal(image[at], offsets[p][at])
        assert np.array_equal(classes.mask[c][classes.neighbours[p]], mask[p])


def _compose(perm, signs):
    mats = sym._matrices(perm, signs)
    keys = {m.tobytes(): i for i, m in enumerate(mats)}
    return np.array([[keys[(a.T @ b).tobytes()] for b in mats] for a in mats])


def test_a_hash_collision_is_caught_and_fitted_alone(monkeypatch):
    rng = np.random.default_rng(5)
    offsets = np.concatenate([_images(rng, 10, 2)[:3], _images(rng, 10, 2)[:2]])
    mask = np.ones(offsets.shape[:2])
    perm, signs = sym.signed_permutations(2)
    group = sym.Symmetries(perm, signs, *(np.zeros((8, 1), dtype=np.int64),) * 4, _compose(perm, signs))
    honest = sym.pattern_classes(offsets, mask, group)
    assert len(honest.offsets) == 2

    # every offset hashing alike makes every set hash alike: one class by hash, split by the exact check
    def alike(keys, seed):
        return np.ones(np.shape(keys[0]) if isinstance(keys, tuple) else keys.shape[:-1], dtype=np.uint64)

    monkeypatch.setattr(sym, "_offset_hashes", alike)
    collided = sym.pattern_classes(offsets, mask, group)
    # with every hash alike the canonical element is arbitrary (the identity): no pattern's offsets
    # are the identity's image of another's, so the exact check refuses every mapping and each
    # pattern is fitted at its own offsets
    assert collided is None
    lattice = sym.pattern_classes(offsets, mask, group, steps=np.array([0.25, 0.25]))  # no prefilter
    assert len(lattice.offsets) == len(offsets) and np.array_equal(lattice.of, np.arange(len(offsets)))
    for p in range(len(offsets)):
        assert np.array_equal(lattice.offsets[lattice.of[p]][lattice.neighbours[p]], offsets[p])


def test_the_kernels_are_radial_and_wrappers_are_looked_through():
    from dtmgen.runtime.local import _TimedKernel
    from dtmgen.runtime.methods.base import ScaledKernel

    kernel = Kernel.make("rsgf", 4.0)
    assert sym.radial(kernel) and sym.radial(_TimedKernel(kernel, {}))
    assert not sym.radial(ScaledKernel(kernel, np.ones(3)))  # each node in its own units: not shared


@pytest.mark.parametrize("spacing", [0.25, 0.3])
def test_a_grid_fits_each_class_once_however_its_nodes_are_split_into_blocks(monkeypatch, spacing):
    from dtmgen.runtime import local

    options = SolveOptions(method="dtm4", order=4, spacing=spacing)
    fitted = _fitted(monkeypatch)
    whole = discretise("poisson2d", options)
    once = fitted[0]
    fitted[0] = 0
    monkeypatch.setattr(local, "CHUNK", 50)  # blocks of 50 nodes, over the thread pool
    blocked = discretise("poisson2d", options)
    assert fitted[0] == once < len(whole.fits.patterns)  # a class is fitted by one block only
    # the canonical images are snapped to the lattice: the same operators bit for bit, even where
    # the spacing (0.3) leaves the nodes' offsets with rounding that differs from node to node
    assert np.array_equal(whole.fits.local, blocked.fits.local)
    assert np.array_equal(whole.fits.offset, blocked.fits.offset)


def test_the_option_reaches_the_fits_and_the_command_line():
    from dtmgen.runtime.local import FitSettings

    assert FitSettings.of(SolveOptions(method="dtm4")).share_mirrors
    assert not FitSettings.of(SolveOptions(method="dtm4", share_mirrors=False)).share_mirrors
    import argparse

    from dtmgen.cli.arguments import add_options
    from dtmgen.cli.solve import SOLVE_ROWS

    parser = argparse.ArgumentParser()
    add_options(parser, SolveOptions, only=SOLVE_ROWS)
    assert parser.parse_args(["--no-mirror-sharing"]).share_mirrors is False
    assert parser.parse_args([]).share_mirrors is True


def _reference_operators(classes, fitted):
    """``H'[k, j, f] = s_k H[t(k), pi(j), f]`` written out by indices and a product with the signs."""
    sym_, e = classes.symmetries, classes.element
    rows = fitted[classes.of[:, None], sym_.free_perm[e]]  # (u, n_free, m, F)
    out = np.take_along_axis(rows, classes.neighbours[:, None, :, None], axis=2)
    return out * sym_.free_sign[e][:, :, None, None]


def _reference_known(classes, fitted):
    """``G'[k, f, e'] = s_k sigma_e' G[t(k), f, tau(e')]`` written out the same way."""
    sym_, e = classes.symmetries, classes.element
    rows = fitted[classes.of[:, None], sym_.free_perm[e]]  # (u, n_free, F, n_e)
    out = np.take_along_axis(rows, sym_.mono_perm[e][:, None, None, :], axis=3)
    return out * (sym_.free_sign[e][:, :, None, None] * sym_.mono_sign[e][:, None, None, :])


@pytest.mark.parametrize(
    ("scene", "options"),
    [
        ("poisson2d", dict(method="dtm4", order=8, spacing=4 / 11, kernel="rsgf", rho=5.0)),
        ("plate", dict(method="dtm4", order=4, spacing=0.1)),  # two fields
        ("poisson3d", dict(method="ssph", order=2, spacing=0.25)),
    ],
    ids=["poisson2d", "plate", "poisson3d"],
)
def test_the_maps_gather_the_signs_bit_for_bit(monkeypatch, scene, options):
    # the operators' and G's maps gather from the fitted values and their negatives: the product
    # with each sign, bit for bit (signed zeros included), on the classes of a real block
    from dtmgen.runtime import local

    found = []
    classify = local.pattern_classes

    def kept(*args, **kwargs):
        found.append(classify(*args, **kwargs))
        return found[-1]

    monkeypatch.setattr(local, "pattern_classes", kept)
    discretise(scene, SolveOptions(**options))
    classes = next(c for c in found if c is not None)
    r, m = classes.offsets.shape[:2]
    n_free, n_e = classes.symmetries.free_perm.shape[1], classes.symmetries.mono_perm.shape[1]
    fields = 2 if scene == "plate" else 1
    rng = np.random.default_rng(1)
    cases = (
        (
            (r, n_free, m, fields),
            lambda f: classes.operators(f, np.empty((classes.count, *f.shape[1:]))),
            _reference_operators,
        ),
        ((r, n_free, fields, n_e), classes.known, _reference_known),
    )
    for shape, mapped, reference in cases:
        fitted = rng.standard_normal(shape)
        fitted.reshape(-1)[::7] = 0.0  # zeros: a sign's product makes -0.0, and so must the gather
        expected, got = reference(classes, fitted), mapped(fitted)
        assert got.shape == expected.shape and got.tobytes() == expected.tobytes()


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_applied_is_each_rows_signed_permutation(dim):
    rng = np.random.default_rng(dim)
    perm, signs = sym.signed_permutations(dim)
    pick = rng.integers(0, len(perm), size=9)
    for offsets in (rng.standard_normal((9, 5, dim)), rng.integers(-9, 9, size=(9, 5, dim))):
        expected = np.stack([x[:, perm[g]] * signs[g] for x, g in zip(offsets, pick, strict=True)])
        got = sym._applied(offsets, perm[pick], signs[pick])
        assert got.dtype == expected.dtype and got.tobytes() == expected.tobytes()


@pytest.mark.parametrize("size", [0, 1, 7, 4459])
def test_first_and_inverse_are_uniques(size):
    rng = np.random.default_rng(size)
    values = rng.integers(0, 2**63, size=max(size // 60, 1), dtype=np.uint64)[rng.integers(0, max(size // 60, 1), size)]
    _, first, inverse = np.unique(values, return_index=True, return_inverse=True)
    got_first, got_inverse = sym.first_and_inverse(values)
    assert np.array_equal(got_first, first) and np.array_equal(got_inverse, inverse.ravel())
    assert got_first.dtype == np.intp and got_inverse.dtype == np.int64


def test_a_mirrored_grids_blocks_are_sized_by_its_per_node_arrays(monkeypatch):
    """On a grid whose fits come from mirror classes the per-node arrays are the supports' index
    differences, not the fits' work arrays: without the supports' classes its blocks are split
    between the threads instead of sized by the work arrays (every block finds its patterns and
    classes again); with them every node is fitted in one pass, its operators numbered as those
    blocks number theirs, bit for bit; without the mirror sharing the blocks stay as the work
    arrays size them."""
    from dtmgen.runtime import local, neighbours

    monkeypatch.setattr(local, "HELPERS", 1, raising=False)  # two threads
    monkeypatch.setattr(local, "BLOCK_BYTES", 2**22)  # work arrays of 4 MiB: small blocks
    calls = []
    block = local._fit_block

    def counted(problem, settings, fitter, centers, *rest):
        calls.append(centers)
        return block(problem, settings, fitter, centers, *rest)

    monkeypatch.setattr(local, "_fit_block", counted)
    options = SolveOptions(method="dtm4", order=2, nodes=1000)
    once = discretise("poisson3d", options).fits
    assert len(calls) == 1  # the supports' classes: one pass
    calls.clear()
    supports = neighbours._supports_on_lattice
    monkeypatch.setattr(neighbours, "_supports_on_lattice", lambda *a: (*supports(*a)[:2], None))
    blocked = discretise("poisson3d", options).fits
    assert len(calls) == 3  # no classes: the first block, then one per thread
    for name in ("patterns", "pattern", "offset", "condition"):
        assert np.array_equal(getattr(once, name), getattr(blocked, name)), name
    calls.clear()
    discretise("poisson3d", SolveOptions(method="dtm4", order=2, nodes=1000, share_mirrors=False))
    assert len(calls) > 3  # the work arrays' blocks (about 140 nodes each)
