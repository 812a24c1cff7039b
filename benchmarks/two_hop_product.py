"""Benchmark: DTM-II's two-hop rows by SciPy's sparse-sparse product (what ``Coupling.rows`` does)
against a dense contraction (each node's test rows times each neighbour's DTM-III operator, one
matrix product per neighbour pattern, in BLAS) reduced onto the two-hop columns by ``bincount``.

Both on the very operands of a real discretisation (laplace2d at 629 nodes, the plate at 793), checked
equal to rounding. The dense form does the multiply-adds faster, but both must reduce ``R m^2 F``
products (rows x neighbours x neighbours' neighbours x fields) onto the two-hop columns, and that
volume, not the arithmetic, is what costs: this is why the product stays SciPy's.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sps

from dtmgen.runtime import discretise, local, uniform_grid
from dtmgen.scene import load_scene

CASES = [
    ("laplace2d", dict(order=3, terms=6, spacing=0.25)),
    ("plate", dict(order=2, counts=(61, 13))),
]


def best_ms(fn, repeats: int = 7):
    times, out = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return 1e3 * min(times), out


def operands(scene_name: str, opts: dict):
    """The coupling, its rows' arguments and the neighbours' DTM-III fits of one discretisation."""
    scene = load_scene(scene_name)
    opts = dict(opts)
    if "counts" in opts:
        opts["nodes"] = uniform_grid(scene, counts=opts.pop("counts"))
    seen, fits3 = [], []
    rows, matrix = local.Coupling.rows, local.LocalFits.H

    def spy_rows(self, *args):
        seen.append((self, *args))
        return rows(self, *args)

    def spy_matrix(self):
        fits3.append(self)
        return matrix.fget(self)

    local.Coupling.rows, local.LocalFits.H = spy_rows, property(spy_matrix)
    try:
        discretise(scene, method="dtm2", **opts)
    finally:
        local.Coupling.rows, local.LocalFits.H = rows, matrix
    return seen[-1], fits3[-1]


def dense_rows(coupling, nodes, slots, on_free, fits3, chunk: int = 64) -> sps.csr_matrix:
    """The same rows by a dense contraction per neighbour pattern and a bincount reduction."""
    n, n_free, m, _ = coupling.weights.shape
    F = fits3.patterns.shape[-1]
    grouped = np.zeros((n, int(slots.max(initial=0)) + 1, n_free))
    grouped[nodes, slots] = on_free
    blocks = (grouped @ coupling.weights.reshape(n, n_free, -1))[nodes, slots].reshape(-1, n_free)
    R = len(nodes)
    middle = coupling.index[nodes]  # (R, m): the neighbours whose fits the rows combine
    pattern = fits3.pattern[middle].ravel()
    order = np.argsort(pattern, kind="stable")
    cuts = np.flatnonzero(np.diff(pattern[order])) + 1
    operators = fits3.patterns.reshape(len(fits3.patterns), n_free, -1)
    g = np.empty((R * m, m * F))
    for group in np.split(order, cuts):
        g[group] = blocks[group] @ operators[pattern[group[0]]]
    cols = (fits3.index[middle][:, :, :, None] * F + np.arange(F)).reshape(R, -1)
    g = g.reshape(R, -1)
    width = n * F
    parts = []
    for lo in range(0, R, chunk):
        hi = min(R, lo + chunk)
        key = (np.arange(hi - lo)[:, None] * width + cols[lo:hi]).ravel()
        dense = np.bincount(key, weights=g[lo:hi].ravel(), minlength=(hi - lo) * width)
        nz = np.flatnonzero(dense)
        parts.append((nz // width + lo, nz % width, dense[nz]))
    r, c, v = (np.concatenate(p) for p in zip(*parts, strict=True))
    return sps.csr_matrix((v, (r, c)), shape=(R, width))


def main() -> None:
    print(f"{'case':<22} {'rows':>5} {'m':>3} {'R m^2 F':>9} | {'SciPy ms':>9} {'dense ms':>9} {'SciPy/dense':>11}")
    for scene_name, opts in CASES:
        (coupling, nodes, slots, on_free), fits3 = operands(scene_name, opts)
        t_scipy, reference = best_ms(lambda: coupling.rows(nodes, slots, on_free))  # noqa: B023
        t_dense, dense = best_ms(lambda: dense_rows(coupling, nodes, slots, on_free, fits3))  # noqa: B023
        scale = abs(reference).max()
        assert abs(reference - dense).max() <= 1e-12 * scale, "the two products differ"
        m = coupling.index.shape[1]
        volume = len(nodes) * m * m * fits3.patterns.shape[-1]
        print(
            f"{scene_name + ' dtm2':<22} {len(nodes):>5} {m:>3} {volume:>9} | {t_scipy:>9.2f} {t_dense:>9.2f} "
            f"{t_scipy / t_dense:>11.2f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
