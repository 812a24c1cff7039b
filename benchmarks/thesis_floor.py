"""Benchmark: what a thousandth of the thesis's CPU time leaves, for the two methods that miss it.

Tables 5.6 and 5.8 give SSPH 1.68 s (laplace2d, 629 nodes) and 3.99 s (plate, 793 nodes), DTM-II
20.8 s and 50.33 s; the performance issue asks for a thousandth of each. This times, in isolation
and best of many, the compiled kernels that no solve of the same discretisation can skip:

* the support search (KD-tree build and pair query), for node sets that need one (a uniform grid
  on a box takes its supports from its stencil, in numpy, since the fifth session: no search);
* the global direct solve: the faster of LAPACK's banded LU (factor, solve and condition
  estimate, in the order the solve uses: the grid's band order since the fifth session) and
  SuperLU (factor and solve only, so a generous floor);
* for DTM-II, the sparse-sparse product that forms its two-hop rows (``Coupling.rows``: the
  neighbours' DTM-III fits contracted with each node's test rows; since the sixth session only
  the rows of distinct keys, copied across the lattice), timed on the very operands the
  assembly gives it;

and prints their sum beside the whole ``solve`` and the budget.
"""

from __future__ import annotations

import scipy.sparse.linalg as spla
from scipy.linalg import lapack
from scipy.spatial import cKDTree
from timing import best_ms, machine_speed

from dtmgen.runtime import coupling, discretise, solve, uniform_grid
from dtmgen.runtime.linear import _banded_condition, _banded_form, _unknown_order
from dtmgen.scene import load_scene

CASES = [  # scene, method, thesis seconds (Tables 5.6, 5.8), options
    ("laplace2d", "ssph", 1.68, dict(order=2, spacing=0.25)),
    ("plate", "ssph", 3.99, dict(order=2, counts=(61, 13))),
    ("laplace2d", "dtm2", 20.8, dict(order=3, terms=6, spacing=0.25)),
    ("plate", "dtm2", 50.33, dict(order=2, counts=(61, 13))),
]


def options(scene, opts: dict) -> dict:
    opts = dict(opts)
    if "counts" in opts:
        opts["nodes"] = uniform_grid(scene, counts=opts.pop("counts"))
    return opts


def support_search(points, radius) -> float:
    return best_ms(lambda: cKDTree(points).query_pairs(radius, output_type="ndarray"))


def direct_floor(matrix, rhs, order=None) -> tuple[str, float]:
    """The faster direct solve, the banded LU in the order the solve uses (``order``)."""
    permutation, kl, ku, band = _banded_form(matrix, None, order)
    copy = best_ms(lambda: band.copy(order="F"))

    def banded():
        lu, pivots, _ = lapack.dgbtrf(band.copy(order="F"), kl, ku, overwrite_ab=1)
        lapack.dgbtrs(lu, kl, ku, rhs[permutation], pivots)
        _banded_condition(lu, pivots, kl, ku, 1.0)  # the solve's estimate: dgbcon's algorithm

    csc = matrix.tocsc()
    t_banded = best_ms(banded) - copy
    t_superlu = best_ms(lambda: spla.splu(csc, permc_spec="MMD_AT_PLUS_A").solve(rhs))
    if t_banded <= t_superlu:
        return f"banded LU + solve + cond (kl = {kl}, ku = {ku})", t_banded
    return "SuperLU factor + solve", t_superlu


def coupling_product(scene, opts) -> float:
    """The assembly's two-hop rows, on the operands of a real discretisation, as it forms them
    (shared across the lattice on these grids: one product per distinct key)."""
    seen = []
    original = coupling.Coupling.rows

    def spy(self, *args, **kwargs):
        seen.append((self, args, kwargs))
        return original(self, *args, **kwargs)

    coupling.Coupling.rows = spy
    try:
        discretise(scene, method="dtm2", **opts)
    finally:
        coupling.Coupling.rows = original
    c, args, kwargs = seen[-1]
    return best_ms(lambda: c.rows(*args, **kwargs), repeats=20)


def main() -> None:
    print(machine_speed())
    for scene_name, method, thesis_s, raw in CASES:
        scene = load_scene(scene_name)
        opts = options(scene, raw)
        d = discretise(scene, method=method, **opts)
        parts = {}
        if d.nodes.lattice is None:  # a tensor grid's supports need no search
            parts["KD-tree + pair query"] = support_search(d.nodes.points, d.kernel.radius * d.h)
        name, t = direct_floor(d.matrix, d.rhs, _unknown_order(d.band_order, d.basis.fields))
        parts[name] = t
        if method == "dtm2":
            parts["two-hop product (Coupling.rows)"] = coupling_product(scene, opts)
        whole = min(solve(scene, method=method, **opts).timings["total"] for _ in range(10)) * 1e3
        budget = thesis_s  # ms: a thousandth of the thesis's seconds
        floor = sum(parts.values())
        print(f"{scene_name} {method}, {d.nodes.count} nodes, {d.matrix.shape[0]} unknowns, {d.matrix.nnz} nonzeros")
        for part, ms in parts.items():
            print(f"  {part:<46} {ms:8.3f} ms")
        print(f"  {'sum of the compiled kernels':<46} {floor:8.3f} ms")
        print(f"  {'whole solve (best of 10)':<46} {whole:8.3f} ms")
        print(f"  thesis / 1000: {budget:.2f} ms; floor / budget {floor / budget:.2f}, ", end="")
        print(f"whole / budget {whole / budget:.2f}")
        print(flush=True)
    print(machine_speed())


if __name__ == "__main__":
    main()
