"""Node generation: quality against the published figures, throughput, and what a lattice
interior buys the fits. Prints every figure; writes the node pictures of docs/geometry.md.

    .venv/bin/python benchmarks/run.py node_generation                   # everything (about a minute)
    .venv/bin/python benchmarks/run.py node_generation --set parts=quality  # the unit-square table only

Quality (docs/geometry.md): the unit square at spacing 0.025, as van der Sande & Fornberg (2019)
compared Slak-Kosec's and Fornberg-Flyer's generators (their Table 1: N, packing density, mesh
ratio). Throughput: nodes per second of generate_nodes, best of three, on an L-shaped polygon,
against the targets of at least 10^5 nodes/s in 2D and 10^6 nodes in under 20 s, and on the 3D
box minus a ball (block_cavity) with a lattice interior and with the front throughout. What the lattice
buys: the local work (kernel, local solves, assembly) of lshape at spacing 0.005 on a lattice
interior and on a front-filled one, against the target that scattered nodes' fits cost at most
twice a lattice's at the same count.
"""

from __future__ import annotations

import time

import numpy as np
import sympy as sp

from benchmarks.suite import Report
from dtmgen import Scene, SolveOptions, dirichlet, load_scene, solve
from dtmgen.outputs.nodes import plot_nodes
from dtmgen.runtime import discretise
from dtmgen.runtime.nodes import Spacing, generate_nodes
from dtmgen.runtime.nodes.quality import PUBLISHED, node_quality
from dtmgen.scene.domains import Polygon

QUICK = (
    "the quality table as in a full run; throughput at 10^4-10^5 nodes, one repeat; the lattice's gain at "
    "spacing 0.05; two node pictures"
)
PARTS = ("quality", "throughput", "lattice", "pictures")
#: Node generation in 2D: at least this many nodes a second ...
NODES_PER_SECOND = 1e5
#: ... and 10^6 nodes in under this many seconds.
MILLION_SECONDS = 20.0
#: Scattered nodes' fits cost at most this many times a lattice's at the same count.
SCATTERED_OVER_LATTICE = 2.0
x, y = sp.symbols("x y")
u = sp.Function("u")


def laplace_scene(domain) -> Scene:
    lap = u(x, y).diff(x, 2) + u(x, y).diff(y, 2)
    return Scene("bench", (x, y), (u,), (sp.Eq(lap, 0),), domain, (dirichlet("all", u(x, y), 0),))


def best_of(fn, repeat=3):
    """The least wall time of ``repeat`` calls of ``fn`` (s) and the last call's result."""
    times, out = [], None
    for _ in range(repeat):
        tick = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - tick)
    return min(times), out


def quality_table(report: Report) -> None:
    square = laplace_scene(Polygon([[0, 0], [1, 0], [1, 1], [0, 1]], "wall"))
    print("unit square, spacing 0.025 (published: van der Sande & Fornberg 2019, Table 1)")
    print(f"{'generator':<28}{'N':>7}{'packing':>9}{'mesh ratio':>12}{'separation':>12}{'covering':>10}")
    for name, fig in PUBLISHED.items():
        n = {"Slak-Kosec": 1429, "Fornberg-Flyer": 1492, "square lattice": 1681}[name]
        print(f"{name + ' (published)':<28}{n:>7}{fig['packing_density']:>9.2f}{fig['mesh_ratio']:>12.3f}")
    for label, fill, candidates in (
        ("dtmgen lattice", "lattice", None),
        ("dtmgen front, 12 candidates", "scattered", 12),
        ("dtmgen front, 16 (default)", "scattered", 16),
        ("dtmgen front, 24 candidates", "scattered", 24),
    ):
        nodes = generate_nodes(square, 0.025, fill=fill, candidates=candidates)
        q = node_quality(nodes, square.domain)
        print(
            f"{label:<28}{nodes.count:>7}{q.packing_density:>9.3f}{q.mesh_ratio:>12.3f}{q.separation:>12.3f}"
            f"{q.covering:>10.3f}"
        )
        name = f"unit square, {label}"
        report.figure(f"{name}: nodes", nodes.count, "", "spacing 0.025")
        report.figure(f"{name}: packing density", q.packing_density, "")
        report.figure(f"{name}: mesh ratio", q.mesh_ratio, "")
        report.figure(f"{name}: separation", q.separation, "")
        report.figure(f"{name}: covering", q.covering, "")


def throughput(report: Report) -> None:
    lshape = laplace_scene(Polygon([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], "wall"))
    print(f"\nthroughput on the L-shape (3 units of area), best of {1 if report.quick else 3}")
    print(f"{'fill':<34}{'N':>10}{'seconds':>10}{'nodes/s':>12}")
    fine, coarse = (0.0055, 0.0173) if report.quick else (0.00173, 0.0055)
    cases = [
        ("lattice", coarse),
        ("lattice", fine),
        ("scattered", coarse),
        ("scattered", fine),
        ("scattered, 0.001 + 0.05 r", "0.001 + 0.05*sqrt((x-1)^2 + (y-1)^2)"),
    ]
    for label, h in cases:
        fill = "scattered" if label.startswith("scattered") else "lattice"
        repeat = 1 if report.quick or (isinstance(h, float) and h < 0.002) else 3
        seconds, nodes = best_of(lambda h=h, fill=fill: generate_nodes(lshape, h, fill=fill), repeat)
        print(f"{label:<34}{nodes.count:>10}{seconds:>10.3f}{nodes.count / seconds:>12.3g}")
        name = f"L-shape, {label}" if isinstance(h, str) else f"L-shape, {label}, spacing {h:g}"
        report.figure(f"{name}: nodes", nodes.count, "")
        report.figure(f"{name}: seconds", seconds, "s", f"best of {repeat}")
        report.figure(f"{name}: nodes/s", nodes.count / seconds, "")
        if isinstance(h, float):
            report.target(f"{name}: nodes/s", ">=", NODES_PER_SECOND, "at least 10^5 nodes/s in 2D")
        if isinstance(h, float) and h == fine:
            report.figure(
                f"{name}: seconds per 10^6 nodes",
                1e6 * seconds / nodes.count,
                "s",
                f"at the rate measured on {nodes.count} nodes",
            )
            report.target(f"{name}: seconds per 10^6 nodes", "<", MILLION_SECONDS, "10^6 nodes in 2D in under 20 s")
    ball = load_scene("block_cavity")
    for h in (0.2,) if report.quick else (0.1, 0.05):
        for fill in ("auto", "scattered"):
            repeat = 1 if report.quick else 3
            seconds, nodes = best_of(lambda h=h, fill=fill: generate_nodes(ball, h, fill=fill), repeat)
            label = f"3D box minus ball ({'lattice' if fill == 'auto' else 'front'}), {h:g}"
            print(f"{label:<34}{nodes.count:>10}{seconds:>10.3f}{nodes.count / seconds:>12.3g}")
            name = f"block_cavity, {'lattice' if fill == 'auto' else 'front'}, spacing {h:g}"
            report.figure(f"{name}: nodes", nodes.count, "")
            report.figure(f"{name}: seconds", seconds, "s", f"best of {repeat}")
            report.figure(f"{name}: nodes/s", nodes.count / seconds, "")


def lattice_buys(report: Report) -> None:
    """The same L-shape problem at the same spacing on a lattice interior and on a front-filled
    one: distinct neighbour patterns and local work, dtm3 and dtm4 at order 4."""
    spacing = 0.05 if report.quick else 0.005
    repeats = 1 if report.quick else 2
    print(f"\nwhat the lattice interior buys (lshape, spacing {spacing:g}, order 4)")
    print(f"{'method':<8}{'fill':<11}{'N':>8}{'patterns':>10}{'local work s':>14}{'error %':>12}")
    for method in ("dtm3", "dtm4"):
        per_node, total = {}, {}
        for fill in ("lattice", "scattered"):
            best = None
            for _ in range(repeats):
                r = solve("lshape", SolveOptions(method=method, order=4, spacing=spacing, fill=fill, estimate=False))
                work = r.timings["kernel"] + r.timings["local_solve"] + r.timings["assembly"]
                best = work if best is None else min(best, work)
            d = discretise("lshape", SolveOptions(method=method, order=4, spacing=spacing, fill=fill))
            patterns = len(d.fits.patterns)
            print(f"{method:<8}{fill:<11}{r.nodes.count:>8}{patterns:>10}{best:>14.3f}{r.l2_error_percent:>12.3g}")
            name = f"lshape {method} order 4, {'front' if fill == 'scattered' else fill} interior"
            report.figure(f"{name}: nodes", r.nodes.count, "", f"spacing {spacing:g}")
            report.figure(f"{name}: distinct patterns", patterns, "")
            report.figure(f"{name}: local work", best, "s", f"kernel + local solves + assembly, best of {repeats}")
            report.figure(f"{name}: L2 error", r.l2_error_percent, "%")
            per_node[fill], total[fill] = best / r.nodes.count, best
        ratio = total["scattered"] / total["lattice"]
        report.figure(f"lshape {method} order 4: local work, front / lattice", ratio, "x", "about the same count")
        name = f"lshape {method} order 4: local work per node, front / lattice"
        report.figure(name, per_node["scattered"] / per_node["lattice"], "x", "side by side in one run")
        report.target(
            name, "<=", SCATTERED_OVER_LATTICE, "scattered nodes' fits cost at most twice a grid's at the same count"
        )


def pictures(report: Report) -> None:
    cases = (
        ("lshape", 0.1, "auto"),
        ("lshape", "0.02 + 0.1*sqrt((x-1)^2 + (y-1)^2)", "auto"),
        ("ellipse_robin", 0.1, "auto"),
        ("nafems_le1", 0.1, "auto"),
        ("lame", 0.1, "scattered"),
        ("bracket", 0.1, "auto"),
        ("block_cavity", 0.2, "auto"),
    )
    for name, spacing, fill in cases[:2] if report.quick else cases:
        scene = load_scene(name)
        nodes = generate_nodes(scene, spacing, fill=fill)
        q = node_quality(nodes, scene.domain, None if isinstance(spacing, float) else Spacing.of(spacing, scene))
        tag = "graded" if isinstance(spacing, str) else fill
        path = report.output_path(f"docs/figures/nodes_{name}_{tag}.png")
        title = (
            f"{name}: {nodes.count} nodes, spacing {spacing}, {fill}\n"
            f"separation {q.separation:.2f}, mesh ratio {q.mesh_ratio:.2f}, packing {q.packing_density:.2f}"
        )
        plot_nodes(nodes, path, title)
        print(f"wrote {path} ({title.splitlines()[1]})")
        report.figure(f"picture {name} {tag}: nodes", nodes.count, "", f"spacing {spacing}")
        report.figure(f"picture {name} {tag}: mesh ratio", q.mesh_ratio, "")


def run(report: Report, *, parts: str = ",".join(PARTS)) -> None:
    """``parts``: which of quality, throughput, lattice, pictures to run (comma-separated)."""
    chosen = [p.strip() for p in parts.split(",") if p.strip()]
    unknown = sorted(set(chosen) - set(PARTS))
    if unknown:
        raise ValueError(f"unknown part(s) {unknown}; choose among {', '.join(PARTS)}")
    np.set_printoptions(precision=4)
    if "quality" in chosen:
        quality_table(report)
    if "throughput" in chosen:
        throughput(report)
    if "lattice" in chosen:
        lattice_buys(report)
    if "pictures" in chosen:
        pictures(report)
