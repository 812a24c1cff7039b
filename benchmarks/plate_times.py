"""Benchmark: the plate runs of Table 5.8 (DTM-II, DTM-III, SSPH at 64, 217 and 793 nodes).

The thesis's Matlab code took 50.33 s (DTM-II), 42.16 s (DTM-III) and 3.99 s (SSPH) at 793 nodes.
Prints our whole solve (generate from cache, neighbours, local systems, assembly, solve) per run.
"""

from __future__ import annotations

from dtmgen.runtime import solve, uniform_grid
from dtmgen.scene import load_scene

THESIS = {"dtm2": (0.31, 2.91, 50.33), "dtm3": (0.23, 2.38, 42.16), "ssph": (0.04, 0.11, 3.99)}
GRIDS = ((16, 4), (31, 7), (61, 13))


def main() -> None:
    scene = load_scene("plate")
    print(
        f"{'method':<6} {'grid':>6} {'nodes':>6} {'ours (s)':>9} {'thesis (s)':>10} {'thesis / ours':>13} {'L2 %':>8}"
    )
    for method, thesis in THESIS.items():
        for counts, reference in zip(GRIDS, thesis, strict=True):
            nodes = uniform_grid(scene, counts=counts)
            solve(scene, method=method, order=2, nodes=nodes)  # warm the module cache
            r = solve(scene, method=method, order=2, nodes=nodes)
            total = r.timings["total"]
            print(
                f"{method:<6} {counts[0]:>3}x{counts[1]:<2} {r.nodes.count:>6} {total:>9.3f} {reference:>10.2f} "
                f"{reference / total:>13.0f} {r.l2_error_percent:>8.3g}"
            )


if __name__ == "__main__":
    main()
