"""Benchmark: the local work of one solve with the supports searched (KD-tree) and taken from the
tensor grid's stencil (``NodeSet.lattice``), in fresh processes, alternating.

poisson2d, dtm3 order 2, rho 3, 10^5 and 10^6 nodes. Each run is its own process (``python
benchmarks/lattice_supports.py NODES kd|lattice``) so neither inherits the other's warm memory;
the node set is made before the timed solve, so ``neighbours`` is the support search alone.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace

STAGES = ("neighbours", "kernel", "local_solve", "assembly", "solve")
ROUNDS = 2


def run(nodes: int, supports: str) -> dict:
    from dtmgen.runtime import solve, uniform_grid
    from dtmgen.scene import load_scene

    solve("poisson2d", method="dtm3", order=2, nodes=1000, parameter=3.0)  # module cached, imports warm
    scene = load_scene("poisson2d")
    grid = uniform_grid(scene, nodes=nodes)
    if supports == "kd":
        grid = replace(grid, lattice=None)
    return {**solve(scene, method="dtm3", order=2, nodes=grid, parameter=3.0).timings, "count": grid.count}


def main() -> None:
    if len(sys.argv) == 3:
        timings = run(int(sys.argv[1]), sys.argv[2])
        print(timings["count"], " ".join(f"{timings[k]:.4f}" for k in STAGES))
        return
    print(f"{'nodes':>8} {'supports':>8} | " + " ".join(f"{k:>11}" for k in STAGES) + f" | {'local work':>10}")
    for nodes in (100_000, 1_000_000):
        for _ in range(ROUNDS):
            for supports in ("kd", "lattice"):
                out = subprocess.run(
                    [sys.executable, __file__, str(nodes), supports], capture_output=True, text=True, check=True
                )
                count, *values = out.stdout.split()
                t = dict(zip(STAGES, map(float, values), strict=True))
                local = t["neighbours"] + t["kernel"] + t["local_solve"] + t["assembly"]
                print(
                    f"{count:>8} {supports:>8} | " + " ".join(f"{t[k]:>11.3f}" for k in STAGES) + f" | {local:>10.3f}",
                    flush=True,
                )


if __name__ == "__main__":
    main()
