"""Start-up of the command line: ``dtmgen --version``, a warm ``dtmgen solve`` of poisson2d (dtm4 order
6, 629 nodes, the error estimate on) and a warm solve of 50 nodes (the same at spacing 1), each in fresh
processes with a filled cache, and what each imports.

Each command runs once to fill its cache, then ``repeats`` times in fresh processes (the median wall
time is the figure). The imports are read from ``python -X importtime``: the self times of every
module of a package, summed (numpy, scipy, SymPy, jinja2, dtmgen, the rest), and whether SymPy was
imported at all (a cached solve needs no symbolic work: dtmgen/codegen/compiled_scene.py). Last, the
stages of a warm 629-node solve in this process (``dtmgen.runtime.solve``'s own timings).

With ``--set baseline=PATH``, ``PATH`` a checkout of another commit (``git worktree add /tmp/base
COMMIT``, or ``git archive COMMIT | tar -x -C /tmp/base``), every command also runs from there, in
processes alternating with this checkout's and with caches of its own, and the figures compare them:
docs/benchmarks.md's "Start-up" table is such a run.
"""

from __future__ import annotations

import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.common.checkouts import checkouts
from benchmarks.suite import Report

QUICK = "one timed run of each command instead of five, no baseline"
COMMANDS = {
    "dtmgen --version": ["--version"],
    "warm solve, 629 nodes": ["solve", "poisson2d", "--method", "dtm4", "--order", "6", "--spacing", "0.25"],
    "warm solve, 50 nodes": ["solve", "poisson2d", "--method", "dtm4", "--order", "6", "--spacing", "1"],
}
PACKAGES = ("numpy", "scipy", "sympy", "jinja2", "dtmgen")
#: A warm command with 50 nodes spends most of its time importing where imports take more than this share.
IMPORT_SHARE_TARGET = 0.5


def _env(source: Path, cache: str) -> dict:
    return {**os.environ, "PYTHONPATH": str(source), "DTMGEN_CACHE": cache}


def _run(command: list[str], env: dict, **kwargs) -> subprocess.CompletedProcess:
    """``command`` in the checkout ``env`` names (``python -m`` puts the working folder first on the
    path: run from elsewhere, another checkout's ``dtmgen`` would be imported instead)."""
    return subprocess.run(command, check=True, capture_output=True, env=env, cwd=env["PYTHONPATH"], **kwargs)


def _wall(args: list[str], env: dict) -> float:
    start = time.perf_counter()
    _run([sys.executable, "-m", "dtmgen", *args], env)
    return time.perf_counter() - start


def import_times(args: list[str], env: dict) -> dict[str, float]:
    """Seconds of ``python -X importtime`` self time per package (and ``"all"``) of one command."""
    out = _run([sys.executable, "-X", "importtime", "-m", "dtmgen", *args], env, text=True)
    totals = dict.fromkeys((*PACKAGES, "other", "all"), 0.0)
    for line in out.stderr.splitlines():
        match = re.match(r"import time:\s+(\d+) \|\s+\d+ \|\s*([\w.]+)", line)
        if not match:
            continue
        seconds, root = int(match.group(1)) / 1e6, match.group(2).split(".")[0]
        totals[root if root in PACKAGES else "other"] += seconds
        totals["all"] += seconds
    totals["sympy imported"] = float(any(re.search(r"\|\s*sympy$", line) for line in out.stderr.splitlines()))
    return totals


#: The stages of a solve's ``timings`` (dtmgen.runtime.solve), in the order they run.
STAGES = ("scene", "generate", "neighbours", "kernel", "local_solve", "assembly", "solve")


def in_process_stages(report: Report, repeats: int) -> None:
    """Where a warm 629-node solve's time goes, in this process: the library call's own stages in
    the fastest of ``repeats`` warm calls (one call's, so that they add up to its total), the checks
    before the nodes and after the global solve as the rest."""
    from dtmgen import SolveOptions
    from dtmgen.runtime import solve

    options = SolveOptions(method="dtm4", order=6, spacing=0.25, kernel="rsgf", rho=5.0)
    solve("poisson2d", options)  # the module, the kernel derivatives and the compiled scene cached
    fastest = min((solve("poisson2d", options).timings for _ in range(repeats)), key=lambda t: t["total"])
    total = fastest["total"]
    print(f"\nin process, warm dtmgen.runtime.solve('poisson2d', dtm4, order 6, 629 nodes), fastest of {repeats}:")
    for stage in (*STAGES, "rest"):
        value = total - sum(fastest.get(s, 0.0) for s in STAGES) if stage == "rest" else fastest.get(stage, 0.0)
        print(f"  {stage:<12}{value * 1e3:8.2f} ms  {value / total:6.1%}")
        report.figure(f"in process, 629 nodes: {stage}", value * 1e3, "ms", f"warm, fastest of {repeats}")
    print(f"  {'total':<12}{total * 1e3:8.2f} ms")
    report.figure("in process, 629 nodes: total", total * 1e3, "ms", f"warm, fastest of {repeats}")


def run(report: Report, *, baseline: str = "", repeats: int = 5) -> None:
    sources = checkouts(baseline, report.quick)
    repeats = 1 if report.quick else repeats
    with tempfile.TemporaryDirectory() as tmp:
        envs = {label: _env(path, os.path.join(tmp, label.replace(" ", "-"))) for label, path in sources.items()}
        for env in envs.values():
            for args in COMMANDS.values():
                _wall(args, env)  # fills the cache: the module, the kernel derivatives, the compiled scene
        walls = {(label, name): [] for label in sources for name in COMMANDS}
        for _ in range(repeats):
            for name, args in COMMANDS.items():
                for label, env in envs.items():  # alternating: both see the machine as it is
                    walls[(label, name)].append(_wall(args, env))
        imports = {(label, name): import_times(COMMANDS[name], envs[label]) for label in sources for name in COMMANDS}
    print(f"fresh processes, a filled cache, median of {repeats}:")
    header = f"{'command':<24}{'source':<15}{'wall s':>8}{'imports s':>10}" + "".join(f"{p:>8}" for p in PACKAGES)
    print(header + "  SymPy")
    for name in COMMANDS:
        for label in sources:
            wall, found = statistics.median(walls[(label, name)]), imports[(label, name)]
            cells = "".join(f"{found[p]:8.3f}" for p in PACKAGES)
            sympy = "yes" if found["sympy imported"] else "no"
            print(f"{name:<24}{label:<15}{wall:8.3f}{found['all']:10.3f}{cells}  {sympy}")
            suffix = "" if label == "this checkout" else f" ({label})"
            report.figure(f"{name}, wall{suffix}", wall, "s", f"median of {repeats}")
            report.figure(f"{name}, imports{suffix}", found["all"], "s", "python -X importtime, self times summed")
            report.figure(f"{name}, SymPy imports{suffix}", found["sympy"], "s")
    for name in COMMANDS:
        if "baseline" in sources:
            ratio = statistics.median(walls[("baseline", name)]) / statistics.median(walls[("this checkout", name)])
            report.figure(f"{name}, baseline / this checkout", ratio, "x", "wall, alternating fresh processes")
    in_process_stages(report, 5 if report.quick else 30)
    share = imports[("this checkout", "warm solve, 50 nodes")]["all"] / statistics.median(
        walls[("this checkout", "warm solve, 50 nodes")]
    )
    report.figure("warm solve, 50 nodes, imports / wall", share, "x")
    report.target(
        "warm solve, 50 nodes, imports / wall",
        "<",
        IMPORT_SHARE_TARGET,
        "a command that solves a 50-node scene does not spend most of its time importing",
    )
    report.target(
        "warm solve, 629 nodes, SymPy imports",
        "<=",
        0.0,
        "a cached solve imports no SymPy",
        also_quick=True,
    )
