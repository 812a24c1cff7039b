"""Benchmark: the local work of a variable-coefficient scene against the same scene with constant
coefficients, side by side at 10^5 nodes.

``diffusion2d`` (div(k grad u) = f, k = 1 + x^2 + sin(pi y)/2, flux on the right edge) against
``constant``: the same domain, grid and boundary kinds with k = 1 (a Poisson problem), per method
and order. Local work is what ``solve`` reports as ``assemble``: the node-dependent reduction
(variable coefficients only), kernel evaluations, local fits and assembly. Each case runs twice
in one process (the first warms the module and kernel caches) and the second is timed; the two
scenes alternate, three rounds, and the best is kept. Run: ``.venv/bin/python
benchmarks/variable_coefficients.py [NODES]``.
"""

from __future__ import annotations

import sys

import sympy as sp
from timing import machine_speed

from dtmgen import Box, Scene, boundary_equations, dirichlet, load_scene
from dtmgen.runtime import solve

CASES = [("dtm4", 2), ("dtm4", 4), ("dtm4", 6), ("dtm3", 2), ("dtm3", 4), ("ssph", 2), ("ssph", 4)]


def constant_scene() -> Scene:
    x, y = sp.symbols("x y")
    u = sp.Function("u")(x, y)
    nx, ny = sp.symbols("nx ny")
    exact = sp.exp(x) * sp.sin(sp.pi * y) + x * y
    laplacian = u.diff(x, 2) + u.diff(y, 2)
    flux = nx * exact.diff(x) + ny * exact.diff(y)
    return Scene(
        name="constant",
        coordinates=(x, y),
        fields=(u,),
        equations=(sp.Eq(laplacian, laplacian.subs(u, exact).doit()),),
        domain=Box([[0, 1], [0, 1]]),
        boundary=(
            dirichlet("all", u, exact),
            boundary_equations("right", [sp.Eq(nx * u.diff(x) + ny * u.diff(y), flux)]),
        ),
        exact={u: exact},
    )


def local_work(scene, method: str, order: int, nodes: int) -> tuple[float, float]:
    solve(scene, method=method, order=order, nodes=2000)  # generate and cache the module and kernels
    result = solve(scene, method=method, order=order, nodes=nodes)
    return result.timings["assemble"], result.l2_error_percent


def main() -> None:
    nodes = int(sys.argv[1]) if len(sys.argv) > 1 else 100_000
    variable, constant = load_scene("diffusion2d"), constant_scene()
    print(machine_speed())
    print(f"local work at {nodes} nodes (s, best of 3 alternated rounds; error %)")
    print(f"{'method':<6} {'order':>5} | {'variable k':>10} {'error':>9} | {'constant k':>10} {'error':>9} | ratio")
    for method, order in CASES:
        best_v = best_c = float("inf")
        for _ in range(3):
            tv, ev = local_work(variable, method, order, nodes)
            tc, ec = local_work(constant, method, order, nodes)
            best_v, best_c = min(best_v, tv), min(best_c, tc)
        row = f"{method:<6} {order:>5} | {best_v:>10.3f} {ev:>9.2e} | {best_c:>10.3f} {ec:>9.2e}"
        print(f"{row} | {best_v / best_c:5.2f}")
    print(machine_speed())


if __name__ == "__main__":
    main()
