"""Benchmark: assemble + solve of poisson2d with dtm3 and 6 terms at 629, 10^4 and 10^5 nodes.

The thesis's Matlab code took 15 s for DTM-III at 629 nodes (Table 5.6, laplace2d). Prints the
per-stage times, the cost per node of the local work and of the whole solve, and the L2 error.
"""

from __future__ import annotations

import resource
import sys

from dtmgen.runtime import solve

CASES = (("poisson2d", 629), ("poisson2d", 10_000), ("poisson2d", 100_000), ("laplace2d", 629))


def main() -> None:
    counts = [int(a) for a in sys.argv[1:]] or None
    print(
        f"{'scene':<10} {'nodes':>7} {'neighbours':>10} {'assemble':>9} {'solve':>8} {'total':>8} "
        f"{'us/node local':>13} {'us/node total':>13} {'L2 %':>10}"
    )
    for scene, nodes in CASES:
        if counts and nodes not in counts:
            continue
        solve(scene, method="dtm3", order=3, terms=6, nodes=nodes)  # warm: module generated and cached
        r = solve(scene, method="dtm3", order=3, terms=6, nodes=nodes)
        t = r.timings
        local = t["neighbours"] + t["assemble"]
        print(
            f"{scene:<10} {r.nodes.count:>7} {t['neighbours']:>10.3f} {t['assemble']:>9.3f} {t['solve']:>8.3f} "
            f"{t['total']:>8.3f} {1e6 * local / r.nodes.count:>13.1f} {1e6 * t['total'] / r.nodes.count:>13.1f} "
            f"{r.l2_error_percent:>10.4g}"
        )
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak resident memory of the run: {peak:.0f} MiB")
    print("thesis (Table 5.6, laplace2d, DTM-III, 629 nodes, Matlab): 15 s")


if __name__ == "__main__":
    main()
