"""Benchmark: a tensor grid's own band order (``Lattice.band_order``) against reverse Cuthill-McKee
for the banded LU, on the same matrices in one run.

For each case: the band (``kl = ku``) in either order, the whole ``solve_linear(..., "banded")``
(band form with its ordering, factorisation, solve, condition estimate, residual) best of 20
(of 5 above 10^4 unknowns), alternating, and what ``direct`` picks with the grid order. The
solutions are checked equal to rounding.
"""

from __future__ import annotations

import time

import numpy as np

from dtmgen.runtime import discretise, uniform_grid
from dtmgen.runtime.linear import _banded_form, _unknown_order, solve_linear
from dtmgen.scene import load_scene

CASES = [  # scene, method, options
    ("laplace2d", "ssph", dict(order=2, spacing=0.25)),
    ("laplace2d", "dtm3", dict(order=3, terms=6, spacing=0.25)),
    ("laplace2d", "dtm2", dict(order=3, terms=6, spacing=0.25)),
    ("plate", "ssph", dict(order=2, counts=(61, 13))),
    ("plate", "dtm3", dict(order=2, counts=(61, 13))),
    ("plate", "dtm2", dict(order=2, counts=(61, 13))),
    ("poisson2d", "dtm3", dict(order=2, nodes=5000)),
    ("poisson3d", "dtm4", dict(order=2, nodes=3000)),
]


def main() -> None:
    head = f"{'case':<22} {'unknowns':>8} | {'RCM kl':>6} {'grid kl':>7} | "
    print(head + f"{'RCM ms':>8} {'grid ms':>8} {'RCM/grid':>8} | direct picks")
    for scene_name, method, raw in CASES:
        scene = load_scene(scene_name)
        opts = dict(raw)
        if "counts" in opts:
            opts["nodes"] = uniform_grid(scene, counts=opts.pop("counts"))
        d = discretise(scene, method=method, **opts)
        F = d.basis.fields
        n = d.matrix.shape[0]
        _, kl_rcm, _, _ = _banded_form(d.matrix, None)
        _, kl_grid, _, _ = _banded_form(d.matrix, None, _unknown_order(d.band_order, F))
        repeats = 20 if n < 10_000 else 5
        best = {"rcm": np.inf, "grid": np.inf}
        results = {}
        for _ in range(repeats):
            for name, order in (("rcm", None), ("grid", d.band_order)):
                start = time.perf_counter()
                results[name] = solve_linear(d.matrix, d.rhs, "banded", fields=F, band_order=order)
                best[name] = min(best[name], time.perf_counter() - start)
        scale = np.abs(results["rcm"].values).max()
        assert np.allclose(results["grid"].values, results["rcm"].values, rtol=0, atol=1e-8 * scale)
        picks = solve_linear(d.matrix, d.rhs, "direct", fields=F, band_order=d.band_order).solver
        print(
            f"{scene_name + ' ' + method:<22} {n:>8} | {kl_rcm:>6} {kl_grid:>7} | {best['rcm'] * 1e3:>8.2f} "
            f"{best['grid'] * 1e3:>8.2f} {best['rcm'] / best['grid']:>8.2f} | {picks}",
            flush=True,
        )


if __name__ == "__main__":
    main()
