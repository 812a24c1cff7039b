"""Benchmark: DTM-II's two-hop rows (``Coupling.rows``), three ways, on the very operands of a real
discretisation (laplace2d at 629 nodes, the plate at 793), each checked equal to the first:

* every row by SciPy's sparse-sparse product (what any node set gets), each row's one-hop part
  (the node's own fit) included in the product as the assembly asks;
* every row by a dense contraction (each row's part of ``left`` times each neighbour's DTM-III
  operator, one BLAS product per neighbour pattern, reduced onto the two-hop columns by
  ``bincount``): the fifth session's negative result, kept for the record;
* the rows shared across the lattice (sixth session, the default on a tensor grid): one product
  per distinct key, copied to the other rows shifted by their node numbers.

The dense form does the multiply-adds faster, but both whole-row forms must reduce ``R m^2 F``
products onto the two-hop columns, and that volume, not the arithmetic, is what costs; sharing
cuts ``R`` itself.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sps

from dtmgen.runtime import coupling, discretise, uniform_grid
from dtmgen.runtime.distinct import distinct_rows
from dtmgen.scene import load_scene

CASES = [
    ("laplace2d", dict(order=3, terms=6, spacing=0.25)),
    ("plate", dict(order=2, counts=(61, 13))),
]


def best_ms(fn, repeats: int = 15):
    times, out = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return 1e3 * min(times), out


def operands(scene_name: str, opts: dict):
    """The coupling and its rows' arguments in one discretisation."""
    scene = load_scene(scene_name)
    opts = dict(opts)
    if "counts" in opts:
        opts["nodes"] = uniform_grid(scene, counts=opts.pop("counts"))
    seen = []
    rows = coupling.Coupling.rows

    def spy_rows(self, *args, **kwargs):
        seen.append((self, *args))
        return rows(self, *args, **kwargs)

    coupling.Coupling.rows = spy_rows
    try:
        discretise(scene, method="dtm2", **opts)
    finally:
        coupling.Coupling.rows = rows
    return seen[-1]


def dense_rows(c: coupling.Coupling, nodes, on_free, own, chunk: int = 64) -> sps.csr_matrix:
    """Every row by a dense contraction per neighbour pattern and a bincount reduction, with
    the rows' one-hop parts ``own`` added as a sparse matrix."""
    n_free, m = c.weights.shape[1], c.index.shape[1]
    F = c.operators.shape[-1]
    blocks = c._blocks(nodes, np.ascontiguousarray(on_free)).reshape(-1, n_free)
    R, N = len(nodes), len(c.index)
    middle = c.index[nodes]  # (R, m): the neighbours whose fits the rows combine
    pattern = c.operator_pattern[middle].ravel()
    order = np.argsort(pattern, kind="stable")
    cuts = np.flatnonzero(np.diff(pattern[order])) + 1
    operators = c.operators.reshape(len(c.operators), n_free, -1)
    g = np.empty((R * m, m * F))
    for group in np.split(order, cuts):
        g[group] = blocks[group] @ operators[pattern[group[0]]]
    cols = (c.index[middle][:, :, :, None] * F + np.arange(F)).reshape(R, -1)
    g = g.reshape(R, -1)
    width = N * F
    parts = []
    for lo in range(0, R, chunk):
        hi = min(R, lo + chunk)
        key = (np.arange(hi - lo)[:, None] * width + cols[lo:hi]).ravel()
        dense = np.bincount(key, weights=g[lo:hi].ravel(), minlength=(hi - lo) * width)
        nz = np.flatnonzero(dense)
        parts.append((nz // width + lo, nz % width, dense[nz]))
    r, col, v = (np.concatenate(p) for p in zip(*parts, strict=True))
    own_cols = (c.index[nodes][:, :, None] * F + np.arange(F)).reshape(R, -1)
    one_hop = sps.csr_matrix(
        (np.asarray(own).ravel(), own_cols.ravel(), np.arange(0, own_cols.size + 1, own_cols.shape[1])),
        shape=(R, width),
    )
    return sps.csr_matrix((v, (r, col)), shape=(R, width)) + one_hop


def main() -> None:
    head = f"{'case':<16} {'rows':>5} {'distinct':>8} {'R m^2 F':>9} |"
    print(f"{head} {'SciPy ms':>9} {'dense ms':>9} {'shared ms':>10} {'SciPy/shared':>12}")
    for scene_name, opts in CASES:
        c, nodes, on_free, own = operands(scene_name, opts)
        t_scipy, reference = best_ms(lambda: c.rows(nodes, on_free, own, on_lattice=False))  # noqa: B023
        t_dense, dense = best_ms(lambda: dense_rows(c, nodes, on_free, own))  # noqa: B023
        t_shared, shared = best_ms(lambda: c.rows(nodes, on_free, own, on_lattice=True))  # noqa: B023
        scale = abs(reference).max()
        assert abs(reference - dense).max() <= 1e-12 * scale, "the dense contraction differs"
        assert abs(reference - shared).max() <= 1e-12 * scale, "the shared rows differ"
        m, F = c.index.shape[1], c.operators.shape[-1]
        keys = np.column_stack(
            [
                np.ascontiguousarray(on_free).view(np.int64),
                c.pattern[nodes],
                c.operator_pattern[c.index[nodes]],
                np.ascontiguousarray(own).reshape(len(nodes), -1).view(np.int64),
            ]
        )
        distinct = len(distinct_rows(keys)[0])
        print(
            f"{scene_name + ' dtm2':<16} {len(nodes):>5} {distinct:>8} {len(nodes) * m * m * F:>9} | "
            f"{t_scipy:>9.2f} {t_dense:>9.2f} {t_shared:>10.2f} {t_scipy / t_shared:>12.2f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
