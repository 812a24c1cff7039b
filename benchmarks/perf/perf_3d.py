"""The cost per node of 3D local work beside 2D at the same order, and what the default support
gives in 3D, in one run.

For DTM-IV at orders 2 and 4: poisson2d and poisson3d on uniform grids of about the same count,
and block_cavity (generated 3D nodes: a lattice interior, a ball's surface), each with the
default support (``runtime/support.py``: the first step of its ladder whose corner support holds
1.5 neighbour values per local unknown) and, in 3D, with the smaller supports that the same
corner rule would pick if the ladder began below the thesis's rho = 4 (explicit ``rho`` with
``h_factor=1``): neighbours per node, distinct patterns, local work per node (kernel, local solves,
assembly, best of ``rounds``, and each stage's best), the whole solve per node
(``dtmgen.runtime.solve`` from the scene: nodes, supports, local work, the global solve by ``auto``
and the local expansions, best of ``rounds``) and the L2 error against the scene's exact
solution. The figures: each case's local work and whole solve per node and error, and 3D's over
2D's per node at each order with the default support (the goal: 3D at the cost per node of 2D at
the same order). Then the uniform grids' local solves alone, stage by stage (:func:`fit_stages`),
2D beside 3D at orders 2 and 4, and their global matrix's assembly stage by stage
(:func:`assembly_stages`, us a node and ns an entry, beside the whole-matrix path), also at 10^5
nodes in 2D and 125 000 in 3D at order 4.

With ``--set baseline=PATH`` (a checkout of another commit: ``git archive COMMIT | tar -x -C
/tmp/base``) every case runs in fresh processes alternating between the two checkouts, ``pairs``
times (the best of ``rounds`` in each process, then the least over the processes), and the table
shows both with the baseline's local work and whole solve over this checkout's.

    .venv/bin/python benchmarks/run.py perf_3d [--set nodes=27000] [--set rounds=3] [--set baseline=PATH]
        [--set pairs=2]
"""

from __future__ import annotations

import functools
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.common.checkouts import checkouts
from benchmarks.suite import Report

#: 3D's local work per node at most this many times 2D's at the same order.
THREE_OVER_TWO = 1.0
QUICK = (
    "grids of about 10^3 nodes instead of 27 000 (and the assembly's not at 10^5 and 125 000) and block_cavity at "
    "spacing 0.25 instead of 0.1, one round"
)
#: The stages of the local work (``discretise``'s timings).
STAGES = ("kernel", "local_solve", "assembly")


def cases(size: int, spacing: float) -> list[tuple[str, str, dict, float | None]]:
    """``(label, scene, options, rho)``: rho None is the default support."""
    out = []
    for order in (2, 4):
        out.append((f"poisson2d, order {order}", "poisson2d", dict(method="dtm4", order=order, nodes=size), None))
        out.append((f"poisson3d, order {order}", "poisson3d", dict(method="dtm4", order=order, nodes=size), None))
        for rho in (2.5, 3.0):
            out.append((f"poisson3d, order {order}", "poisson3d", dict(method="dtm4", order=order, nodes=size), rho))
    out.append(("block_cavity, order 2", "block_cavity", dict(method="dtm4", order=2, spacing=spacing), None))
    out.append(("block_cavity, order 2", "block_cavity", dict(method="dtm4", order=2, spacing=spacing), 2.5))
    return out


def measure(scene_name: str, options: dict, rho: float | None, rounds: int) -> dict:
    """One case in this process: its supports, the best of ``rounds`` of each stage and of the
    local work per node (us), the best whole solve per node (us) and the error; ``skipped`` where
    the corner support holds too few neighbours for an explicit ``rho``."""
    from dtmgen import SolveOptions
    from dtmgen.runtime.solver import discretise, prepare, solve
    from dtmgen.runtime.support import corner_count, local_unknowns
    from dtmgen.scene import load_scene

    scene = load_scene(scene_name)
    if rho is not None:
        unknowns = local_unknowns(scene, options["order"], None, "dtm")
        corner = corner_count(rho, scene.dimension)
        if corner < 1.5 * unknowns:
            return {"skipped": f"corner holds {corner} < 1.5 x {unknowns} unknowns"}
        options = dict(options, rho=rho, h_factor=1.0)
    setup = prepare(scene, SolveOptions(**options))
    best = dict.fromkeys((*STAGES, "local"), np.inf)
    for _ in range(rounds):
        t = discretise(setup.scene, setup=setup).timings
        for stage in STAGES:
            best[stage] = min(best[stage], t[stage])
        best["local"] = min(best["local"], sum(t[stage] for stage in STAGES))
    patterns = discretise(setup.scene, setup=setup).fits.patterns.shape[0]
    whole = np.inf
    for _ in range(rounds):
        result = solve(scene, SolveOptions(**options))
        whole = min(whole, result.timings["total"] - result.timings["scene"] - result.timings["generate"])
    n = setup.nodes.count
    row = {k: 1e6 * v / n for k, v in best.items()}
    return row | {
        "nodes": n,
        "support": f"rho {setup.kernel.parameter:g}, h {setup.h / setup.nodes.spacing:g}",
        "neighbours": float(setup.neighbours.mask.sum(axis=1).mean()),
        "patterns": int(patterns),
        "whole": 1e6 * whole / n,
        "error": float(result.l2_error_percent),
        "solver": str(result.extra["solver"]),
    }


#: The local solves of a tensor grid's mirrored fits, stage by stage (:func:`fit_stages`): the label,
#: then ``(module, attribute)`` of each function whose wall seconds make the stage.
FIT_STAGES = (
    ("patterns", (("local", "_lattice_patterns"), ("local", "support_offsets"), ("local", "_block_layout"))),
    ("classes", (("local", "pattern_classes"),)),
    ("class fits", (("symmetry", "_fit_classes"),)),
    ("operators", (("PatternClasses", "operators"),)),
    ("G", (("PatternClasses", "known"),)),
    ("known part", (("least_squares", "known_offset"),)),
)


def timed(function, stage: str, spent: dict[str, float]):
    """``function`` adding its seconds to ``spent[stage]`` at each call (a stage's time inside a solve)."""

    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        tick = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            spent[stage] = spent.get(stage, 0.0) + time.perf_counter() - tick

    return wrapper


def fit_stages(scene_name: str, options: dict, rounds: int) -> dict:
    """The local fits of one case (``local_fits`` alone, after one warm call) split into the stages
    of :data:`FIT_STAGES` and the rest, each the best of ``rounds`` in us a node: the wall seconds
    of those functions, timed by wrapping them for the run (all of them run on the calling thread;
    the known part's batches inside it over the threads)."""

    from dtmgen import SolveOptions
    from dtmgen.runtime import local, symmetry
    from dtmgen.runtime.local import FitSettings, ScaledBasis, local_fits
    from dtmgen.runtime.methods import least_squares
    from dtmgen.runtime.solver import prepare
    from dtmgen.scene import load_scene

    owners = {"local": local, "symmetry": symmetry, "least_squares": least_squares}
    owners["PatternClasses"] = symmetry.PatternClasses
    spent: dict[str, float] = {}
    saved = []

    setup = prepare(load_scene(scene_name), SolveOptions(**options))
    basis = ScaledBasis.from_module(setup.module, setup.h, setup.at, setup.sources, setup.required)
    problem, settings = setup.fit_problem(basis), FitSettings.of(setup.options)
    local_fits(problem, settings)  # warm: the kernel's derivatives
    best: dict[str, float] = {}
    try:
        for stage, functions in FIT_STAGES:
            for owner, name in functions:
                if hasattr(owners[owner], name):
                    saved.append((owners[owner], name, getattr(owners[owner], name)))
                    setattr(owners[owner], name, timed(getattr(owners[owner], name), stage, spent))
        for _ in range(rounds):
            spent.clear()
            tick = time.perf_counter()
            local_fits(problem, settings)
            spent["local solves"] = time.perf_counter() - tick
            spent["rest"] = spent["local solves"] - sum(v for k, v in spent.items() if k != "local solves")
            for stage, seconds in spent.items():
                best[stage] = min(best.get(stage, np.inf), seconds)
    finally:
        for owner, name, function in reversed(saved):
            setattr(owner, name, function)
    return {stage: 1e6 * seconds / setup.nodes.count for stage, seconds in best.items()}


def print_fit_stages(report: Report, size: int, rounds: int) -> None:
    """:func:`fit_stages` of the uniform grids at orders 2 and 4, 2D beside 3D, as a table and figures."""
    labels = [stage for stage, _ in FIT_STAGES] + ["rest", "local solves"]
    print("\nthe local solves of the uniform grids, stage by stage (us a node, best of each; default supports)")
    print(f"{'stage':<14}" + "".join(f"{f'{d}D o{o}':>9}" for o in (2, 4) for d in (2, 3)) + f"{'3D/2D o4':>10}")
    rows = {
        (dim, order): fit_stages(f"poisson{dim}d", dict(method="dtm4", order=order, nodes=size), rounds)
        for order in (2, 4)
        for dim in (2, 3)
    }
    for stage in labels:
        values = [rows[key].get(stage, 0.0) for key in ((2, 2), (3, 2), (2, 4), (3, 4))]
        ratio = values[3] / values[2] if values[2] > 0 else float("nan")
        print(f"{stage:<14}" + "".join(f"{v:>9.3f}" for v in values) + f"{ratio:>10.1f}")
        for (dim, order), value in zip(((2, 2), (3, 2), (2, 4), (3, 4)), values, strict=True):
            report.figure(f"poisson{dim}d, order {order}: local solves' {stage} per node", value, "us", "one pass")


#: The assembly of the global matrix, stage by stage (:func:`assembly_stages`): the label, then the
#: functions of ``dtmgen.runtime.assembly`` (``"RowBlocks.build"``: a method) whose wall seconds make it.
ASSEMBLY_STAGES = (
    ("rows", ("global_rows",)),
    ("pattern rows", ("pattern_rows",)),
    ("tables", ("final_pattern_rows",)),
    ("support check", ("supports_at_offsets",)),
    ("written rows", ("RowBlocks.build",)),
    ("their scaling", ("row_largest", "scale_rows", "drop_negligible")),
    ("final rows", ("place_final_rows",)),
)


def assembly_stages(scene_name: str, options: dict, rounds: int) -> dict:
    """The assembly of one case after its fits (``assemble(equilibrate=True)``, as ``discretise``
    calls it) split into the stages of :data:`ASSEMBLY_STAGES` and the rest (the rows' coefficient
    operators, right-hand sides, counts), each the best of ``rounds`` in us a node, and beside it
    the whole-matrix path (``FUSED_ROWS = False``: every row written, then sorted, summed,
    equilibrated and pruned over the whole matrix), timed in alternation; ``entries``: the
    matrix's stored entries (after the pruning), the same on both paths."""

    from dtmgen import SolveOptions
    from dtmgen.runtime import assembly
    from dtmgen.runtime.negligible import drop_negligible
    from dtmgen.runtime.solver import equilibrate_rows, fitted, prepare
    from dtmgen.scene import load_scene

    setup, basis, fits, _ = fitted(prepare(load_scene(scene_name), SolveOptions(**options)))
    arguments = (setup.module, basis, setup.nodes, setup.neighbours, fits, setup.sources)
    conditions = setup.scene.conditions_needed
    spent: dict[str, float] = {}

    def whole_path():
        saved = assembly.FUSED_ROWS
        assembly.FUSED_ROWS = False
        try:
            system = assembly.assemble(*arguments, conditions)
            matrix, _ = equilibrate_rows(system.matrix, basis.fields, in_place=True)
            drop_negligible(matrix)
        finally:
            assembly.FUSED_ROWS = saved
        return matrix

    entries = assembly.assemble(*arguments, conditions, equilibrate=True).matrix.nnz  # warm
    best: dict[str, float] = {}
    saved = []
    for _ in range(rounds):
        tick = time.perf_counter()
        whole_path()
        best["whole-matrix path"] = min(best.get("whole-matrix path", np.inf), time.perf_counter() - tick)
        try:
            for stage, names in ASSEMBLY_STAGES:
                for name in names:
                    owner, attribute = (assembly.RowBlocks, "build") if "." in name else (assembly, name)
                    saved.append((owner, attribute, getattr(owner, attribute)))
                    setattr(owner, attribute, timed(getattr(owner, attribute), stage, spent))
            spent.clear()
            tick = time.perf_counter()
            assembly.assemble(*arguments, conditions, equilibrate=True)
            spent["assembly"] = time.perf_counter() - tick
        finally:
            for owner, attribute, function in reversed(saved):
                setattr(owner, attribute, function)
            saved.clear()
        spent["rest"] = spent["assembly"] - sum(v for k, v in spent.items() if k != "assembly")
        for stage, seconds in spent.items():
            best[stage] = min(best.get(stage, np.inf), seconds)
    n = setup.nodes.count
    return {stage: 1e6 * seconds / n for stage, seconds in best.items()} | {"entries": entries, "nodes": n}


def print_assembly_stages(report: Report, cases: list[tuple[int, int, int]], rounds: int) -> None:
    """:func:`assembly_stages` of poisson2d and poisson3d grids ``(dimension, order, nodes)``, as a
    table (us a node and ns an entry) and figures."""
    labels = [stage for stage, _ in ASSEMBLY_STAGES] + ["rest", "assembly", "whole-matrix path"]
    rows = {
        case: assembly_stages(f"poisson{case[0]}d", dict(method="dtm4", order=case[1], nodes=case[2]), rounds)
        for case in cases
    }
    names = [f"{d}D o{o} {n // 1000}k" for d, o, n in cases]
    print("\nthe assembly of the uniform grids' global matrix, stage by stage (best of each; default supports):")
    print("us a node, and in brackets ns an entry of the equilibrated, pruned matrix")
    print(f"{'stage':<18}" + "".join(f"{name:>19}" for name in names))
    print(f"{'entries a row':<18}" + "".join(f"{rows[c]['entries'] / rows[c]['nodes']:>19.1f}" for c in cases))
    for stage in labels:
        cells = []
        for case in cases:
            us = rows[case].get(stage, 0.0)
            ns = 1e3 * us * rows[case]["nodes"] / rows[case]["entries"]
            cells.append(f"{us:>10.3f} ({ns:>5.2f})")
        print(f"{stage:<18}" + "".join(f"{cell:>19}" for cell in cells))
    for case, name in zip(cases, names, strict=True):
        row = rows[case]
        report.figure(f"{name}: assembly per node", row["assembly"], "us", f"best of {rounds}")
        report.figure(f"{name}: assembly per entry", 1e3 * row["assembly"] * row["nodes"] / row["entries"], "ns")
        ratio = row["whole-matrix path"] / row["assembly"]
        report.figure(f"{name}: whole-matrix path / assembly", ratio, "x", "alternated rounds, one process")


def _worker(source: Path, cache: str, case: tuple, rounds: int) -> dict:
    """:func:`measure` in a fresh process running the checkout ``source`` (this file loaded by its
    path, so the other checkout needs only its ``dtmgen``)."""
    _, scene_name, options, rho = case
    code = (
        "import importlib.util, json; import dtmgen; "
        f"spec = importlib.util.spec_from_file_location('perf_3d_worker', {str(Path(__file__).resolve())!r}); "
        "m = importlib.util.module_from_spec(spec); spec.loader.exec_module(m); "
        f"out = m.measure({scene_name!r}, {options!r}, {rho!r}, {rounds}); out['dtmgen'] = dtmgen.__file__; "
        "print(json.dumps(out))"
    )
    env = {**os.environ, "PYTHONPATH": str(source), "DTMGEN_CACHE": cache}
    done = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, env=env, cwd=source)
    found = json.loads(done.stdout.strip().splitlines()[-1])
    if not Path(found.pop("dtmgen")).resolve().is_relative_to(Path(source).resolve()):
        raise RuntimeError(f"the worker for {source} imported another dtmgen")
    return found


def _least(rows: list[dict]) -> dict:
    """The least of each timing over rows of one case (the other entries from the first)."""
    out = dict(rows[0])
    for key in (*STAGES, "local", "whole"):
        if key in out:
            out[key] = min(row[key] for row in rows)
    return out


def run(report: Report, *, nodes: int = 27_000, rounds: int = 3, baseline: str = "", pairs: int = 2) -> None:
    """``nodes``: about how many grid nodes in 2D and 3D; ``rounds``: best of that many in a
    process; ``baseline``: another checkout, run beside this one in ``pairs`` alternated pairs of
    processes."""
    rounds = 1 if report.quick else rounds
    size = 1_000 if report.quick else nodes
    spacing = 0.25 if report.quick else 0.1
    sources = checkouts(baseline, report.quick)
    all_cases = cases(size, spacing)
    results: dict[str, list[dict]] = {label: [] for label in sources}
    if len(sources) == 1:
        results["this checkout"] = [measure(scene, options, rho, rounds) for _, scene, options, rho in all_cases]
    else:
        with tempfile.TemporaryDirectory() as tmp:
            for case in all_cases:
                runs: dict[str, list[dict]] = {label: [] for label in sources}
                for _ in range(pairs):  # alternating processes: both see the machine as it is
                    for label, source in sources.items():
                        runs[label].append(_worker(source, os.path.join(tmp, label.replace(" ", "-")), case, rounds))
                for label in sources:
                    results[label].append(_least(runs[label]))
    header = (
        f"{'case':<24}{'support':>22}{'source':>15}{'nodes':>7}{'nbrs':>5}{'patterns':>9}{'kernel':>8}{'local':>8}"
        f"{'assembly':>9}{'local work':>11}{'solve':>8}{'solver':>7}{'L2 %':>10}"
    )
    print("per node in us; local work = kernel + local solves + assembly; solve = the whole solve")
    print(header)
    per_node_default: dict[str, float] = {}
    whole_default: dict[str, float] = {}
    for k, (label, _, _, rho) in enumerate(all_cases):
        for source in sources:
            row = results[source][k]
            if "skipped" in row:
                print(f"{label:<24}{f'rho {rho:g}, h 1':>22}{source:>15}   {row['skipped']}")
                continue
            support = row["support"] + ("" if rho is not None else " (default)")
            print(
                f"{label:<24}{support:>22}{source:>15}{row['nodes']:>7}{row['neighbours']:>5.0f}{row['patterns']:>9}"
                f"{row['kernel']:>8.2f}{row['local_solve']:>8.2f}{row['assembly']:>9.2f}{row['local']:>11.2f}"
                f"{row['whole']:>8.1f}{row['solver']:>7}{row['error']:>10.3g}",
                flush=True,
            )
            if source != "this checkout":
                continue
            name = f"{label}, {'default support' if rho is None else f'rho {rho:g}'}"
            note = f"{row['nodes']} nodes, {row['neighbours']:.0f} neighbours, {row['patterns']} patterns"
            report.figure(f"{name}: local work per node", row["local"], "us", f"{note}, best of {rounds}")
            for stage in STAGES:
                report.figure(f"{name}: {stage} per node", row[stage], "us", f"best of {rounds}")
            report.figure(f"{name}: whole solve per node", row["whole"], "us", f"{note}, {row['solver']}")
            report.figure(f"{name}: L2 error", row["error"], "%")
            if "baseline" in sources:
                base = results["baseline"][k]
                if base.get("error") != row["error"]:
                    report.note(
                        f"{name}: the error differs from the baseline's ({base.get('error')} vs {row['error']})"
                    )
                for key, what in (("local", "local work"), ("whole", "whole solve")):
                    ratio = base[key] / row[key]
                    report.figure(
                        f"{name}: {what} per node, baseline / this checkout", ratio, "x", "alternated processes"
                    )
            if rho is None:
                per_node_default[label] = row["local"]
                whole_default[label] = row["whole"]
    for order in (2, 4):
        two, three = per_node_default[f"poisson2d, order {order}"], per_node_default[f"poisson3d, order {order}"]
        name = f"order {order}: 3D / 2D local work per node"
        report.figure(name, three / two, "x", "uniform grids, default supports")
        report.target(name, "<=", THREE_OVER_TWO, "3D at the cost per node of 2D at the same order")
        whole = whole_default[f"poisson3d, order {order}"] / whole_default[f"poisson2d, order {order}"]
        name = f"order {order}: 3D / 2D whole solve per node"
        report.figure(name, whole, "x", "uniform grids, default supports, the global solve by auto")
        report.target(name, "<=", THREE_OVER_TWO, "3D at the cost per node of 2D at the same order")
    print_fit_stages(report, size, rounds)
    large = [] if report.quick else [(2, 4, 100_000), (3, 4, 125_000)]
    grids = dict.fromkeys([(2, 2, size), (3, 2, size), (2, 4, size), (3, 4, size), *large])  # each once
    print_assembly_stages(report, list(grids), rounds)
    if "block_cavity, order 2" in per_node_default:
        ratio = per_node_default["block_cavity, order 2"] / per_node_default["poisson2d, order 2"]
        report.figure("order 2: block_cavity / poisson2d local work per node", ratio, "x", "default supports")
