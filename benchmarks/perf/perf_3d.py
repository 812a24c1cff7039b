"""The cost per node of 3D local work beside 2D at the same order, and what the default support
gives in 3D, in one run.

For DTM-IV at orders 2 and 4: poisson2d and poisson3d on uniform grids of about the same count,
and block_cavity (generated 3D nodes: a lattice interior, a ball's surface), each with the
default support (``runtime/support.py``: the first step of its ladder whose corner support holds
1.5 neighbour values per local unknown) and, in 3D, with the smaller supports that the same
corner rule would pick if the ladder began below the thesis's rho = 4 (explicit ``rho`` with
``h_factor=1``): neighbours per node, distinct patterns, local work per node (kernel, local solves,
assembly, best of ``rounds``), the whole solve per node (``dtmgen.runtime.solve`` from the scene:
nodes, supports, local work, the global solve by ``auto`` and the local expansions, best of
``rounds``) and the L2 error against the scene's exact solution. The figures: each case's local
work and whole solve per node and error, and 3D's over 2D's per node at each order with the
default support (the goal: 3D at the cost per node of 2D at the same order).

    .venv/bin/python benchmarks/run.py perf_3d [--set nodes=27000] [--set rounds=3]
"""

from __future__ import annotations

import numpy as np

from benchmarks.suite import Report
from dtmgen import SolveOptions
from dtmgen.runtime.solver import discretise, prepare, solve
from dtmgen.runtime.support import corner_count, local_unknowns
from dtmgen.scene import load_scene

#: 3D's local work per node at most this many times 2D's at the same order.
THREE_OVER_TWO = 1.0
QUICK = "grids of about 10^3 nodes instead of 27 000 and block_cavity at spacing 0.25 instead of 0.1, one round"


def measure(scene, rounds: int, **options):
    setup = prepare(scene, SolveOptions(**options))
    best = np.inf
    for _ in range(rounds):
        t = discretise(setup.scene, setup=setup).timings
        best = min(best, t["kernel"] + t["local_solve"] + t["assembly"])
    d = discretise(setup.scene, setup=setup)
    whole = np.inf
    for _ in range(rounds):
        result = solve(scene, SolveOptions(**options))
        whole = min(whole, result.timings["total"] - result.timings["scene"] - result.timings["generate"])
    neighbours = float(setup.neighbours.mask.sum(axis=1).mean())
    return setup, best, whole, neighbours, d.fits.patterns.shape[0], result.l2_error_percent, result.extra["solver"]


def run(report: Report, *, nodes: int = 27_000, rounds: int = 3) -> None:
    """``nodes``: about how many grid nodes in 2D and 3D; ``rounds``: best of that many."""
    rounds = 1 if report.quick else rounds
    size = 1_000 if report.quick else nodes
    cases = []
    for order in (2, 4):
        cases.append((f"poisson2d, order {order}", "poisson2d", dict(method="dtm4", order=order, nodes=size), None))
        cases.append((f"poisson3d, order {order}", "poisson3d", dict(method="dtm4", order=order, nodes=size), None))
        for rho in (2.5, 3.0):
            cases.append((f"poisson3d, order {order}", "poisson3d", dict(method="dtm4", order=order, nodes=size), rho))
    spacing = 0.25 if report.quick else 0.1
    cases.append(("block_cavity, order 2", "block_cavity", dict(method="dtm4", order=2, spacing=spacing), None))
    cases.append(("block_cavity, order 2", "block_cavity", dict(method="dtm4", order=2, spacing=spacing), 2.5))
    header = (
        f"{'case':<24}{'support':>16}{'nodes':>8}{'neighbours':>11}{'patterns':>9}{'local us/node':>14}"
        f"{'solve us/node':>14}{'solver':>8}{'L2 %':>11}"
    )
    print(header)
    per_node_default: dict[str, float] = {}
    whole_default: dict[str, float] = {}
    for label, scene_name, options, rho in cases:
        scene = load_scene(scene_name)
        if rho is not None:
            unknowns = local_unknowns(scene, options["order"], None, "dtm")
            corner = corner_count(rho, scene.dimension)
            if corner < 1.5 * unknowns:
                print(f"{label:<24}{f'rho {rho:g}, h 1':>16}   corner holds {corner} < 1.5 x {unknowns} unknowns")
                continue
            options = dict(options, rho=rho, h_factor=1.0)
        setup, seconds, whole, neighbours, patterns, error, solver = measure(scene, rounds, **options)
        support = f"rho {setup.kernel.parameter:g}, h {setup.h / setup.nodes.spacing:g}"
        support += "" if rho is not None else " (default)"
        per_node = 1e6 * seconds / setup.nodes.count
        whole_per_node = 1e6 * whole / setup.nodes.count
        print(
            f"{label:<24}{support:>16}{setup.nodes.count:>8}{neighbours:>11.0f}{patterns:>9}{per_node:>14.1f}"
            f"{whole_per_node:>14.1f}{solver:>8}{error:>11.3g}",
            flush=True,
        )
        name = f"{label}, {'default support' if rho is None else f'rho {rho:g}'}"
        note = f"{setup.nodes.count} nodes, {neighbours:.0f} neighbours, {patterns} patterns"
        report.figure(f"{name}: local work per node", per_node, "us", f"{note}, best of {rounds}")
        report.figure(f"{name}: whole solve per node", whole_per_node, "us", f"{note}, {solver}, best of {rounds}")
        report.figure(f"{name}: L2 error", error, "%")
        if rho is None:
            per_node_default[label] = per_node
            whole_default[label] = whole_per_node
    for order in (2, 4):
        two, three = per_node_default[f"poisson2d, order {order}"], per_node_default[f"poisson3d, order {order}"]
        name = f"order {order}: 3D / 2D local work per node"
        report.figure(name, three / two, "x", "uniform grids, default supports")
        report.target(name, "<=", THREE_OVER_TWO, "3D at the cost per node of 2D at the same order")
        whole = whole_default[f"poisson3d, order {order}"] / whole_default[f"poisson2d, order {order}"]
        name = f"order {order}: 3D / 2D whole solve per node"
        report.figure(name, whole, "x", "uniform grids, default supports, the global solve by auto")
        report.target(name, "<=", THREE_OVER_TWO, "3D at the cost per node of 2D at the same order")
    if "block_cavity, order 2" in per_node_default:
        ratio = per_node_default["block_cavity, order 2"] / per_node_default["poisson2d, order 2"]
        report.figure("order 2: block_cavity / poisson2d local work per node", ratio, "x", "default supports")
