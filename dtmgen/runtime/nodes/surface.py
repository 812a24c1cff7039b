"""Boundary nodes of a 3D domain from its level functions (:mod:`dtmgen.scene.domains.levels`):
corners (three surfaces meet), then edges (two meet: an advancing front along the curve), then
each part's surface (an advancing front in the tangent planes, candidates moved onto the surface
by Newton's steps), all at the spacing. Dense samples of the boundary (grid points near it,
projected) seed every piece the fronts have not reached, so no component is missed."""

from __future__ import annotations

import numpy as np

from ...scene.domains import Domain
from ...scene.domains.levels import level_samples
from .fill import spacing_range
from .front import NodeGrid, advance, resolve
from .spacing import Spacing

#: Grid points per axis of the dense boundary samples, at most.
MAX_SAMPLES_PER_AXIS = 160
TANGENT_CANDIDATES = 12


def surface_nodes(domain: Domain, spacing: Spacing, rank: dict[str, int], rng: np.random.Generator):
    tree = domain.levels()
    leaves = tree.leaves()
    parts = domain.parts
    lows, highs = domain.float_bounds
    scale = domain.scale
    h_min, h_max = spacing_range(domain, spacing, np.empty((0, 3)))
    per_axis = int(min(MAX_SAMPLES_PER_AXIS, max(33, np.ceil(2 * scale / h_min) + 1)))
    samples, active = level_samples(tree, domain.bounds, per_axis)
    res = scale / (per_axis - 1)
    tol = 1e-9 * scale
    distance = np.abs(np.stack([leaf.distance(samples) for leaf in leaves]))
    near = distance < 1.5 * res
    grid = NodeGrid(lows, highs, h_min, h_max, 3)
    out_p, out_part, out_n = [], [], []

    def pick(leaf_ids) -> int:
        return max(leaf_ids, key=lambda k: (rank.get(leaves[k].part, -1), -parts.index(leaves[k].part)))

    def place(points, leaf_of, insert=True):
        if not len(points):
            return
        if insert:  # a front's nodes are in the grid already
            grid.insert(points, spacing.check(points))
        leaf_of = np.asarray(leaf_of)
        normals = np.empty_like(points)
        for k in np.unique(leaf_of):  # each leaf's normals at all its points at once
            at = leaf_of == k
            normals[at] = leaves[k].normal(points[at])
        out_p.append(points)
        out_part.append(np.array([parts.index(leaves[k].part) for k in leaf_of]))
        out_n.append(normals)

    # corners: three surfaces within reach, Newton on the three equations
    triple = np.flatnonzero(near.sum(axis=0) >= 3)
    corner_sets: dict[tuple[int, ...], list[np.ndarray]] = {}
    nearest = [tuple(np.argsort(distance[:, i])[:3]) for i in triple]
    corner_of: dict[int, np.ndarray] = {}  # each sample's corner where its projection lands on all three
    for ids in dict.fromkeys(nearest):  # the samples of each triple of surfaces projected at once
        members = [i for i, other in zip(triple, nearest, strict=True) if other == ids]
        x = _project_many(samples[members], [leaves[k] for k in ids])
        on = (np.abs(tree.evaluate(x)[0]) < tol) & np.all(
            np.abs(np.stack([leaves[k].distance(x) for k in ids])) < tol, axis=0
        )
        corner_of.update((i, row) for i, row, ok in zip(members, x, on, strict=True) if ok)
    for i, ids in zip(triple, nearest, strict=True):  # in the samples' order, as found one by one
        if i in corner_of:
            corner_sets.setdefault(tuple(sorted(ids)), []).append(corner_of[i])
    for ids, found in corner_sets.items():
        found = np.array(found)
        keep = resolve(found, np.full(len(found), 0.25 * h_min))
        for x in found[keep]:
            if not grid.conflicts(x[None], np.array([0.25 * h_min]))[0]:
                place(x[None], [pick(ids)])

    # edges: two surfaces, a front along their intersection
    pairs = np.flatnonzero(near.sum(axis=0) == 2)
    edge_of: dict[tuple[int, int], np.ndarray] = {}
    for i in pairs:
        ids = tuple(sorted(np.argsort(distance[:, i])[:2]))
        edge_of.setdefault(ids, []).append(i)
    for ids, members in edge_of.items():
        a, b = leaves[ids[0]], leaves[ids[1]]
        pts = _project_many(samples[members], [a, b])
        value = tree.evaluate(pts)[0]
        ok = (np.abs(value) < tol) & (np.abs(a.distance(pts)) < tol) & (np.abs(b.distance(pts)) < tol)
        pts = pts[ok]
        if not len(pts):
            continue

        def admit(c, a=a, b=b):
            c = _project_many(c, [a, b])
            ok = (np.abs(tree.evaluate(c)[0]) < tol) & (np.abs(a.distance(c)) < tol) & (np.abs(b.distance(c)) < tol)
            return c, ok

        def propose(p, h, rng, a=a, b=b):
            t = np.cross(a.normal(p), b.normal(p))
            t /= np.linalg.norm(t, axis=1)[:, None]
            return p[:, None, :] + h[:, None, None] * np.stack([t, -t], axis=1)

        placed = fill_piece(grid, pts, spacing, propose, admit, rng)
        place(placed, [pick(ids)] * len(placed), insert=False)

    # surfaces: a front in each part's tangent planes
    for k, leaf in enumerate(leaves):
        pts = samples[active == k]
        if not len(pts):
            continue

        def admit(c, k=k, leaf=leaf):
            c = leaf.project(c)
            value, which = tree.evaluate(c)
            return c, (np.abs(value) < tol) & (which == k)

        def propose(p, h, rng, leaf=leaf):
            n = leaf.normal(p)
            t1 = np.cross(n, np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
            t1 /= np.linalg.norm(t1, axis=1)[:, None]
            t2 = np.cross(n, t1)
            angle = (
                rng.uniform(0, 2 * np.pi, len(p))[:, None]
                + 2 * np.pi * np.arange(TANGENT_CANDIDATES) / TANGENT_CANDIDATES
            )
            return p[:, None, :] + h[:, None, None] * (
                np.cos(angle)[..., None] * t1[:, None, :] + np.sin(angle)[..., None] * t2[:, None, :]
            )

        # the nodes already on this part's rim start its front
        rim = np.vstack(out_p) if out_p else np.empty((0, 3))
        rim = rim[np.abs(leaf.distance(rim)) < tol] if len(rim) else rim
        placed = fill_piece(grid, pts, spacing, propose, admit, rng, rim)
        place(placed, [k] * len(placed), insert=False)
    if not out_p:
        raise ValueError("the domain's boundary has no samples: it is empty or thinner than the sampling grid")
    return np.vstack(out_p), np.concatenate(out_part).astype(np.int64), np.vstack(out_n)


def fill_piece(grid, samples, spacing, propose, admit, rng, rim=None) -> np.ndarray:
    """Fronts over one piece until every sample of it has a node within its spacing: the rim's
    nodes first, then, while samples stay uncovered, those samples as new seeds."""
    placed = []
    if rim is not None and len(rim):
        placed.append(advance(grid, rim, spacing.check(rim), spacing.check, propose, admit, rng))
    for _ in range(1000):
        h = spacing.check(samples)
        open_ = ~grid.conflicts(samples, 1.5 * h)
        if not open_.any():
            break
        seeds, sh = samples[open_], h[open_]
        keep = ~grid.conflicts(seeds, sh)
        seeds, sh = seeds[keep], sh[keep]
        keep = resolve(seeds, sh, grid.zeta)
        seeds, sh = seeds[keep], sh[keep]
        if not len(seeds):
            break
        grid.insert(seeds, sh)
        placed.append(seeds)
        placed.append(advance(grid, seeds, sh, spacing.check, propose, admit, rng))
    return np.vstack(placed) if placed else np.empty((0, 3))


def _project_many(points: np.ndarray, leaves, steps: int = 8) -> np.ndarray:
    """Gauss-Newton steps onto the intersection of the leaves' surfaces (least-norm steps)."""
    x = np.array(points, dtype=float)
    for _ in range(steps):
        g = np.stack([leaf.value(x) for leaf in leaves], axis=1)  # (n, k)
        J = np.stack([leaf.gradient(x) for leaf in leaves], axis=1)  # (n, k, 3)
        JJ = J @ J.transpose(0, 2, 1)
        step = np.linalg.solve(JJ + 1e-300 * np.eye(len(leaves)), g[..., None])[..., 0]
        x -= np.einsum("nkd,nk->nd", J, step)
    return x
