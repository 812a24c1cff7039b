"""The error estimate's cost beside the solve it accompanies, in one run.

For poisson2d (DTM-IV, order 4, about 10^5 nodes: GMRES with AMG) and poisson3d (DTM-IV, order 4,
729 nodes: the banded LU), each round solves once with ``keep_solver=True`` and then estimates
four ways: with the solve's supports and factors or AMG cycle reused and lean references on the
nearest supports (``dtmgen.solve``'s default: ``estimate_error(result, options, reuse)``, the reuse
being what ``dtmgen.runtime.solve`` keeps in ``extra["_reuse"]``; the references fit each node on
its nearest neighbours within the default support, only the nodes their rows use, and assemble
their matrices for products only); the same on the default supports whole (``support="default"``);
references on the default supports fitted at every node and assembled as a solve's
(``lean=False``); and each reference solved whole (``reuse=None``), in an order that turns each
round; best of ``rounds``. Prints the solve's time, the estimates' times and percents, the ratios,
and each reference's seconds by stage for the first two. Target: the estimate at most half the
solve's cost at 10^5 nodes and in 3D. ``cubes``: further poisson3d grids (node counts, comma
separated: ``3375,27000``; 27 000 nodes solve by AMG-GMRES), each solved and estimated the
default way only (``dtmgen.solve``'s), alternated in the same rounds.

    .venv/bin/python benchmarks/run.py perf_estimate [--set rounds=3] [--set cubes=3375,27000]
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks.suite import Report
from dtmgen.drivers.estimate import estimate_error
from dtmgen.options import SolveOptions
from dtmgen.runtime.solver import solve

QUICK = "poisson2d at 2 x 10^3 nodes (solver amg) instead of 10^5 and poisson3d at 216 nodes instead of 729, one round"
#: The estimate costs at most this fraction of the solve's time.
ESTIMATE_OVER_SOLVE = 0.5
#: The estimates of each round: lean references on the nearest supports (the default), on the default
#: supports, references fitted at every node, references solved whole.
VARIANTS = ("nearest", "default", "full", "whole")


def run(report: Report, *, rounds: int = 3, cubes: str = "") -> None:
    """``rounds``: alternated rounds, best of them; ``cubes``: further poisson3d node counts (module
    docstring)."""
    rounds = 1 if report.quick else rounds
    # the quick run forces AMG (auto takes a direct solve below 5 x 10^4 unknowns): the 10^5 nodes' path
    plane = dict(nodes=2_000, solver="amg") if report.quick else dict(nodes=100_000)
    cases = [
        ("poisson2d dtm4 order 4", "poisson2d", dict(method="dtm4", order=4, **plane), VARIANTS),
        (
            "poisson3d dtm4 order 4",
            "poisson3d",
            dict(method="dtm4", order=4, nodes=216 if report.quick else 729),
            VARIANTS,
        ),
    ]
    for count in (int(c) for c in cubes.split(",") if c.strip()):
        cases.append(("poisson3d dtm4 order 4", "poisson3d", dict(method="dtm4", order=4, nodes=count), ("nearest",)))
    for label, scene, options, variants in cases:
        warm = solve(scene, SolveOptions(**dict(options, nodes=min(500, options["nodes"]))), keep_solver=True)
        estimate_error(warm, SolveOptions(**warm.extra["options"]), warm.extra.pop("_reuse"))  # modules cached
        del warm
        best = {"solve": np.inf, "nearest": np.inf, "default": np.inf, "full": np.inf, "whole": np.inf}
        cpu = dict(best)  # CPU seconds (both cores' threads): less moved than wall time by a shared machine's load
        percents, stages = {}, {}
        for r in range(rounds):
            start, ticks = time.perf_counter(), time.process_time()
            result = solve(scene, SolveOptions(**options), keep_solver=True)
            best["solve"] = min(best["solve"], time.perf_counter() - start)
            cpu["solve"] = min(cpu["solve"], time.process_time() - ticks)
            reuse = result.extra.pop("_reuse")
            opts = SolveOptions(**result.extra["options"])
            turn = r % len(variants)
            for key in variants[turn:] + variants[:turn]:
                start, ticks = time.perf_counter(), time.process_time()
                estimate = estimate_error(
                    result,
                    opts,
                    None if key == "whole" else reuse,
                    lean=key != "full",
                    support="nearest" if key == "nearest" else "default",
                )
                seconds = time.perf_counter() - start
                if seconds < best[key]:
                    stages[key] = estimate.stages
                best[key] = min(best[key], seconds)
                cpu[key] = min(cpu[key], time.process_time() - ticks)
                percents[key] = estimate.percent
            del reuse, result
        checked = solve(scene, SolveOptions(**options))
        true, count = checked.l2_error_percent, checked.nodes.count
        ratio = {key: best[key] / best["solve"] for key in variants}
        cpu_ratio = {key: cpu[key] / cpu["solve"] for key in variants}
        name = f"{label}, {count} nodes"
        if variants != VARIANTS:  # a further grid: the default estimate only
            _print_default(label, count, rounds, best, cpu, ratio, cpu_ratio, percents, true, stages)
            _default_figures(report, name, rounds, best, ratio, cpu_ratio, percents, true)
            continue
        print(
            f"\n{label}, {count} nodes, best of {rounds}:\n"
            f"  solve {best['solve']:.3f} s; estimate (lean references on the nearest supports, reusing the "
            f"solver) {best['nearest']:.3f} s ({ratio['nearest']:.2f}x the solve); on the default supports "
            f"{best['default']:.3f} s ({ratio['default']:.2f}x); references on the default supports fitted at every "
            f"node and assembled as a solve's {best['full']:.3f} s ({ratio['full']:.2f}x); each reference solved "
            f"whole {best['whole']:.3f} s ({ratio['whole']:.2f}x)\n"
            f"  CPU seconds: solve {cpu['solve']:.3f}, estimate {cpu['nearest']:.3f} ({cpu_ratio['nearest']:.2f}x), "
            f"default supports {cpu['default']:.3f} ({cpu_ratio['default']:.2f}x), fitted at every node "
            f"{cpu['full']:.3f} ({cpu_ratio['full']:.2f}x), whole {cpu['whole']:.3f} ({cpu_ratio['whole']:.2f}x)\n"
            f"  estimated {percents['nearest']:.6g} % (default supports: {percents['default']:.6g} %, fitted at "
            f"every node: {percents['full']:.6g} %, whole references: {percents['whole']:.6g} %), true {true:.4g} %",
            flush=True,
        )
        for key in ("nearest", "default"):
            for order, stage in stages[key].items():
                parts = ", ".join(
                    f"{name} {value:.3f}" if isinstance(value, float) else f"{name} {value}"
                    for name, value in stage.items()
                )
                print(f"  {key} supports, order {order} reference (s): {parts}", flush=True)
        report.figure(f"{name}: solve", best["solve"], "s", f"best of {rounds}")
        report.figure(f"{name}: estimate", best["nearest"], "s", f"best of {rounds}, nearest supports")
        report.figure(f"{name}: estimate, default supports", best["default"], "s", f"best of {rounds}")
        report.figure(f"{name}: estimate, references fitted at every node", best["full"], "s", f"best of {rounds}")
        report.figure(f"{name}: estimate, references solved whole", best["whole"], "s", f"best of {rounds}")
        report.figure(f"{name}: estimate / solve", ratio["nearest"], "x", "side by side in one run")
        report.target(
            f"{name}: estimate / solve",
            "<=",
            ESTIMATE_OVER_SOLVE,
            "the estimate at no more than half the solve's cost at 10^5 nodes and in 3D",
        )
        report.figure(f"{name}: estimate / solve, CPU seconds", cpu_ratio["nearest"], "x")
        report.figure(f"{name}: default supports / solve", ratio["default"], "x")
        report.figure(f"{name}: default supports / solve, CPU seconds", cpu_ratio["default"], "x")
        report.figure(f"{name}: references fitted at every node / solve", ratio["full"], "x")
        report.figure(f"{name}: references fitted at every node / solve, CPU seconds", cpu_ratio["full"], "x")
        report.figure(f"{name}: whole references / solve", ratio["whole"], "x")
        report.figure(f"{name}: estimated error", percents["nearest"], "%")
        report.figure(f"{name}: estimated error, default supports", percents["default"], "%")
        report.figure(f"{name}: estimated error, references fitted at every node", percents["full"], "%")
        report.figure(f"{name}: estimated error, whole references", percents["whole"], "%")
        report.figure(f"{name}: true error", true, "%")


def _print_default(label, count, rounds, best, cpu, ratio, cpu_ratio, percents, true, stages) -> None:
    print(
        f"\n{label}, {count} nodes, best of {rounds}:\n"
        f"  solve {best['solve']:.3f} s; estimate (lean references on the nearest supports, reusing the "
        f"solver) {best['nearest']:.3f} s ({ratio['nearest']:.2f}x the solve)\n"
        f"  CPU seconds: solve {cpu['solve']:.3f}, estimate {cpu['nearest']:.3f} ({cpu_ratio['nearest']:.2f}x)\n"
        f"  estimated {percents['nearest']:.6g} %, true {true:.4g} %",
        flush=True,
    )
    for order, stage in stages["nearest"].items():
        parts = ", ".join(
            f"{name} {value:.3f}" if isinstance(value, float) else f"{name} {value}" for name, value in stage.items()
        )
        print(f"  nearest supports, order {order} reference (s): {parts}", flush=True)


def _default_figures(report: Report, name, rounds, best, ratio, cpu_ratio, percents, true) -> None:
    report.figure(f"{name}: solve", best["solve"], "s", f"best of {rounds}")
    report.figure(f"{name}: estimate", best["nearest"], "s", f"best of {rounds}, nearest supports")
    report.figure(f"{name}: estimate / solve", ratio["nearest"], "x", "side by side in one run")
    report.figure(f"{name}: estimate / solve, CPU seconds", cpu_ratio["nearest"], "x")
    report.figure(f"{name}: estimated error", percents["nearest"], "%")
    report.figure(f"{name}: true error", true, "%")
