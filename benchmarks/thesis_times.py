"""Benchmark: the thesis's CPU-time tables, Table 5.6 (laplace2d, 629 nodes; poisson2d on the same
nodes) and Table 5.8 (plate, 64 / 217 / 793 nodes), against ours for the same runs.

The thesis's times are Matlab on an Intel Core i7 2.0 GHz laptop. Ours: the whole ``solve``
(cached module, neighbours, local systems, assembly, global solve), best of ten warm runs.
"""

from __future__ import annotations

from timing import machine_speed

from dtmgen.runtime import solve, uniform_grid
from dtmgen.scene import load_scene

TABLE_5_6 = {"dtm1": 15.3, "dtm2": 20.8, "dtm3": 15.0, "ssph": 1.68}  # laplace2d, 629 nodes
TABLE_5_8 = {"dtm2": (0.31, 2.91, 50.33), "dtm3": (0.23, 2.38, 42.16), "ssph": (0.04, 0.11, 3.99)}
GRIDS = ((16, 4), (31, 7), (61, 13))
REPEATS = 10  # best of ten warm runs: the minimum is the stable statistic for millisecond timings


def best(scene, **kwargs):
    solve(scene, **kwargs)
    return min((solve(scene, **kwargs) for _ in range(REPEATS)), key=lambda r: r.timings["total"])


def main() -> None:
    print(machine_speed())
    head = ("scene", "method", "nodes", "ours (s)", "thesis (s)", "thesis / ours", "L2 %")
    print(f"{head[0]:<10} {head[1]:<6} {head[2]:>6} {head[3]:>9} {head[4]:>10} {head[5]:>13} {head[6]:>8}")
    for scene in ("laplace2d", "poisson2d"):
        for method, reference in TABLE_5_6.items():
            opts = {"order": 2} if method == "ssph" or scene == "poisson2d" else {"order": 3, "terms": 6}
            r = best(scene, method=method, spacing=0.25, **opts)
            t = r.timings["total"]
            print(
                f"{scene:<10} {method:<6} {r.nodes.count:>6} {t:>9.4f} {reference:>10.2f} {reference / t:>13.0f} "
                f"{r.l2_error_percent:>8.3g}"
            )
    plate = load_scene("plate")
    for method, thesis in TABLE_5_8.items():
        for counts, reference in zip(GRIDS, thesis, strict=True):
            r = best(plate, method=method, order=2, nodes=uniform_grid(plate, counts=counts))
            t = r.timings["total"]
            print(
                f"{'plate':<10} {method:<6} {r.nodes.count:>6} {t:>9.4f} {reference:>10.2f} {reference / t:>13.0f} "
                f"{r.l2_error_percent:>8.3g}"
            )
    print(machine_speed())


if __name__ == "__main__":
    main()
