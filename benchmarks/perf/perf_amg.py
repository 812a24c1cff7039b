"""The global solve at 10^6 nodes against the 5-point AMG limit, and its memory, side by side.

Three measurements, each case in a fresh process of its own (its peak resident memory its own),
the first alternated over ``rounds`` rounds:

* ``5-point``: the cheapest AMG solve of a Poisson system of the same size, pyamg's classical
  (Ruge-Stueben, pyamg's defaults) AMG as CG's preconditioner to a relative residual of 1e-10 on
  pyamg's 5-point Laplacian (``pyamg.gallery.poisson``), setup and solve (the matrix is made
  beforehand and not timed);
* ``library``: the whole ``dtmgen.solve("poisson2d", ...)``, dtm3 at order 2, on the uniform grid
  of that many nodes, nodes to solution (no error estimate), default options: its stages, its wall
  time and its peak memory; ``command``: the same solve by ``dtmgen solve poisson2d --method dtm3
  --order 2 --nodes N --no-estimate`` (its own process, whose peak memory is the command's); and
  both as a solve that keeps its supports through the global solve and, in the library, reads
  the scene with SymPy (``library, kept``, ``command, kept``: what they did before
  ``runtime/memory.RELEASE_SUPPORTS_FROM`` and the library's compiled scenes), the module and the
  compiled scene cached by a warm-up in each;
* ``variants``: on that discretisation's matrix, GMRES preconditioned by classical AMG built on
  the whole matrix against AMG built on its strong part (``linear.strong_part``, what ``auto``
  does), alternately; and the time a non-converging AMG-GMRES takes to give up (DTM-III at order
  4 on jittered nodes) with the stagnation stop and without it.

Prints the best of the rounds and the ratios. Targets: the whole dtmgen solve within 3x of the
5-point AMG solve at 10^6 nodes, and its peak memory below 1.5 GB per 10^6 nodes in 2D, through
the library and through the command line.

    .venv/bin/python benchmarks/run.py perf_amg [--set nodes=1000000] [--set rounds=2]
"""

from __future__ import annotations

import multiprocessing
import resource
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from benchmarks.suite import Report

QUICK = (
    "10^4 nodes instead of 10^6 with the solver forced to amg (auto takes a direct solve there), the hard system "
    "at 10^4 nodes instead of 10^5, one round"
)
#: The whole dtmgen solve takes at most this many times the 5-point AMG solve at 10^6 nodes ...
OVER_FIVE_POINT = 3.0
#: ... and at most this many GB per 10^6 nodes (2D).
GB_PER_MILLION = 1.5


def peak_mib() -> float:
    """This process's peak resident memory (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def five_point(nodes: int) -> dict:
    """pyamg's classical AMG + CG on the 5-point Laplacian of about ``nodes`` unknowns."""
    import numpy as np
    import pyamg
    import scipy.sparse.linalg as spla
    from threadpoolctl import threadpool_limits

    m = round(nodes**0.5)
    matrix = pyamg.gallery.poisson((m, m), format="csr")
    rhs = np.random.default_rng(0).random(matrix.shape[0])
    with threadpool_limits(1):
        start = time.perf_counter()
        ml = pyamg.ruge_stuben_solver(matrix, max_coarse=500)
        setup = time.perf_counter() - start
        count = [0]
        x, info = spla.cg(
            matrix,
            rhs,
            M=ml.aspreconditioner(),
            rtol=1e-10,
            atol=0.0,
            callback=lambda _: count.__setitem__(0, count[0] + 1),
        )
        seconds = time.perf_counter() - start
    residual = float(np.linalg.norm(matrix @ x - rhs) / np.linalg.norm(rhs))
    return {"unknowns": matrix.shape[0], "setup": setup, "seconds": seconds, "iterations": count[0],
            "residual": residual}  # fmt: skip


def whole_solve(nodes: int, solver: str, kept: bool) -> dict:
    """dtmgen's whole solve through the library, nodes to solution (the module and the compiled
    scene cached by a warm-up); ``kept``: the supports kept through the global solve and the
    scene parsed with SymPy."""
    import dtmgen
    from dtmgen.runtime import memory

    if kept:
        from dtmgen.scene import load_scene

        memory.RELEASE_SUPPORTS_FROM = 2**62
    dtmgen.solve("poisson2d", dtmgen.SolveOptions(method="dtm3", order=2, nodes=1000, estimate=False))  # the cache
    options = dtmgen.SolveOptions(method="dtm3", order=2, nodes=nodes, estimate=False, solver=solver)
    start = time.perf_counter()
    result = dtmgen.solve(load_scene("poisson2d") if kept else "poisson2d", options)
    seconds = time.perf_counter() - start
    t = result.timings
    return {
        "unknowns": int(result.values.size),
        "seconds": seconds,
        "nodes+neighbours": t.get("neighbours", 0.0),
        "local": t["kernel"] + t["local_solve"] + t["assembly"],
        "solve": t["solve"],
        "iterations": result.extra["iterations"],
        "solver": result.extra["solver"],
        "l2_percent": result.l2_error_percent,
        "sympy": "sympy" in sys.modules,
    }


#: The command line in a process of its own (``kept``: with the supports kept through the global solve).
COMMAND = (
    "import sys; from dtmgen.runtime import memory; kept = sys.argv.pop(1) == 'kept'\n"
    "if kept: memory.RELEASE_SUPPORTS_FROM = 2**62\n"
    "from dtmgen.cli import main; code = main(sys.argv[1:]); "
    "print('SYMPY', 'sympy' in sys.modules); sys.exit(code)"
)


def command_solve(nodes: int, solver: str, kept: bool) -> dict:
    """``dtmgen solve`` in a process of its own (after a warm-up command at 1000 nodes): its wall
    time, its stages (from ``--json``) and that process's peak memory (``peak MiB`` is set here)."""
    import json
    import subprocess
    import tempfile

    def command(count: int, out: Path) -> subprocess.CompletedProcess:
        argv = ["solve", "poisson2d", "--method", "dtm3", "--order", "2", "--nodes", str(count), "--no-estimate"]
        argv += ["--solver", solver, "--json", str(out)]
        code = [sys.executable, "-c", COMMAND, "kept" if kept else "released", *argv]
        return subprocess.run(code, capture_output=True, text=True, check=True)

    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "result.json"
        command(1000, out)  # the cache
        before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
        start = time.perf_counter()
        run = command(nodes, out)
        seconds = time.perf_counter() - start
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
        data = json.loads(out.read_text())
    if peak <= before:  # the warm-up's peak is the larger: the solve's own is not known
        raise RuntimeError("the command's peak memory is hidden by its warm-up's")
    t = data["timings"]
    return {
        "unknowns": int(data["unknowns"]),
        "seconds": seconds,  # the process: start-up, the solve and its summary
        "solve total": t["total"],
        "local": t["kernel"] + t["local_solve"] + t["assembly"],
        "solve": t["solve"],
        "iterations": data["iterations"],
        "solver": data["solver"],
        "l2_percent": data["l2_error_percent"],
        "sympy": "SYMPY True" in run.stdout,
        "peak MiB": peak / 1024,
    }


def variants(nodes: int, rounds: int, quick: bool) -> dict:
    """The global solve with AMG on the whole matrix and on its strong part, alternately; the
    time to give up on a system AMG-GMRES does not solve, with and without the stagnation stop."""
    import numpy as np
    import pyamg
    import scipy.sparse.linalg as spla
    from threadpoolctl import threadpool_limits

    from dtmgen import SolveOptions
    from dtmgen.runtime import SolveError, discretise, linear

    d = discretise("poisson2d", SolveOptions(method="dtm3", order=2, nodes=nodes))
    matrix, rhs = d.matrix, d.rhs

    def gmres(strong: bool) -> tuple[float, int]:
        start = time.perf_counter()
        built = linear.strong_part(matrix) if strong else matrix
        ml = pyamg.ruge_stuben_solver(built, max_coarse=500, **linear.RUGE_STUBEN_OPTIONS)
        count = [0]
        x, _ = spla.gmres(
            matrix,
            rhs,
            M=ml.aspreconditioner(cycle="V"),
            rtol=1e-10,
            atol=0.0,
            restart=60,
            maxiter=10,
            callback=lambda _: count.__setitem__(0, count[0] + 1),
            callback_type="pr_norm",
        )
        seconds = time.perf_counter() - start
        if np.linalg.norm(matrix @ x - rhs) > 1e-9 * np.linalg.norm(rhs):
            raise RuntimeError(f"GMRES with AMG on the {'strong part' if strong else 'whole matrix'} did not converge")
        return seconds, count[0]

    out: dict = {"unknowns": matrix.shape[0], "nnz per row": matrix.nnz / matrix.shape[0]}
    out["strong nnz per row"] = linear.strong_part(matrix).nnz / matrix.shape[0]
    with threadpool_limits(1):
        for _ in range(rounds):
            for strong in (False, True):
                seconds, iterations = gmres(strong)
                key = "strong part" if strong else "whole matrix"
                best = out.get(key, (np.inf, 0))
                out[key] = min(best, (seconds, iterations))
        # a system AMG-GMRES does not solve: DTM-III at order 4 on jittered nodes (10^5 at full size)
        spacing = 0.0031746 if not quick else 0.01
        hard = discretise("diffusion2d", SolveOptions(method="dtm3", order=4, spacing=spacing, jitter=0.2))
        out["hard unknowns"] = hard.matrix.shape[0]
        start_at = linear.STAGNATION_START
        for label, start in (("give up, stagnation stop", start_at), ("give up, 600 iterations", 10**9)):
            linear.STAGNATION_START = start
            tick = time.perf_counter()
            try:
                linear.solve_linear(hard.matrix, hard.rhs, "amg")
                out[label] = (time.perf_counter() - tick, "converged")
            except SolveError as exc:
                out[label] = (time.perf_counter() - tick, str(exc).split(";")[0])
            finally:
                linear.STAGNATION_START = start_at
    return out


#: The cases of a round, in the order they run.
CASES = ("5-point", "library", "command", "library, kept", "command, kept")


def child(case: str, nodes: int, rounds: int, quick: bool) -> dict:
    """One case, run in a fresh process: its figures and that process's peak memory (a command's:
    the peak of the command's own process)."""
    solver = "amg" if quick else "auto"
    if case == "5-point":
        result = five_point(nodes)
    elif case.startswith("library"):
        result = whole_solve(nodes, solver, kept=case.endswith("kept"))
    elif case.startswith("command"):
        return command_solve(nodes, solver, kept=case.endswith("kept"))
    else:
        result = variants(nodes, rounds, quick)
    result["peak MiB"] = peak_mib()
    return result


def spawn(case: str, nodes: int, rounds: int, quick: bool) -> dict:
    """:func:`child` in a fresh process (spawned, not forked: nothing of this one's memory)."""
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        return pool.submit(child, case, nodes, rounds, quick).result()


def shown(v) -> str:
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def run(report: Report, *, nodes: int = 1_000_000, rounds: int = 2) -> None:
    """``nodes``: the size of both systems; ``rounds``: alternated rounds, best of them."""
    quick = report.quick
    nodes = 10_000 if quick else nodes
    rounds = 1 if quick else rounds
    best: dict[str, dict] = {}
    for r in range(rounds):
        for case in CASES:
            got = spawn(case, nodes, rounds, quick)
            print(f"round {r + 1} {case:13s}: " + ", ".join(f"{k} {shown(v)}" for k, v in got.items()), flush=True)
            if case not in best or got["seconds"] < best[case]["seconds"]:
                best[case] = got
    ref, ours = best["5-point"], best["library"]
    ratio = ours["seconds"] / ref["seconds"]

    def gb_per_million(case: dict) -> float:
        return case["peak MiB"] * 2**20 / 1e9 / (case["unknowns"] / 1e6)

    print(
        f"\n{nodes:.0e} nodes: 5-point AMG + CG {ref['seconds']:.2f} s ({ref['iterations']} it, "
        f"{ref['peak MiB']:.0f} MiB); dtmgen whole solve {ours['seconds']:.2f} s (local work {ours['local']:.2f} s, "
        f"global solve {ours['solve']:.2f} s, {ours['iterations']} it, L2 {ours['l2_percent']:.3g} %)"
    )
    print(f"dtmgen / 5-point: {ratio:.2f} (target 3)")
    print("peak memory (target below 1.5 GB per 10^6 nodes):")
    for case in CASES[1:]:
        got = best[case]
        print(
            f"  {case:13s} {got['peak MiB']:6.0f} MiB, {gb_per_million(got):.2f} GB per 10^6 nodes "
            f"(best of {rounds}: {got['seconds']:.2f} s, L2 {got['l2_percent']:.6g} %, SymPy "
            f"{'imported' if got['sympy'] else 'not imported'})"
        )
    report.figure("5-point AMG + CG", ref["seconds"], "s", f"{ref['unknowns']} unknowns, {ref['iterations']} it")
    report.figure("5-point AMG + CG: peak memory", ref["peak MiB"], "MiB")
    where = f"{ours['unknowns']} nodes, {ours['solver']}, {ours['iterations']} iterations"
    report.figure("dtmgen whole solve", ours["seconds"], "s", where)
    report.figure("dtmgen whole solve: local work", ours["local"], "s")
    report.figure("dtmgen whole solve: global solve", ours["solve"], "s")
    report.figure("dtmgen whole solve: L2 error", ours["l2_percent"], "%")
    report.figure("dtmgen whole solve: peak memory", ours["peak MiB"], "MiB")
    report.figure("dtmgen / 5-point AMG", ratio, "x", f"best of {rounds} alternated rounds, each in its own process")
    report.target("dtmgen / 5-point AMG", "<=", OVER_FIVE_POINT, "the whole solve within 3x of the 5-point AMG limit")
    report.figure("dtmgen peak memory per 10^6 nodes", gb_per_million(ours), "GB", "2D, dtmgen.solve")
    report.target("dtmgen peak memory per 10^6 nodes", "<", GB_PER_MILLION, "below 1.5 GB per 10^6 nodes in 2D")
    command = best["command"]
    report.figure("dtmgen solve command: peak memory per 10^6 nodes", gb_per_million(command), "GB", "2D")
    report.target(
        "dtmgen solve command: peak memory per 10^6 nodes", "<", GB_PER_MILLION, "below 1.5 GB per 10^6 nodes in 2D"
    )
    report.figure("dtmgen solve command: L2 error", command["l2_percent"], "%")
    for case in ("library, kept", "command, kept"):
        report.figure(f"{case}: peak memory per 10^6 nodes", gb_per_million(best[case]), "GB", "supports kept")
    for case in ("library", "command"):
        kept = best[f"{case}, kept"]
        report.figure(f"{case}: peak memory, kept / released", kept["peak MiB"] / best[case]["peak MiB"], "x")
        report.figure(f"{case}: time, released / kept", best[case]["seconds"] / kept["seconds"], "x")
    v = spawn("variants", nodes, 1 if quick else 3, quick)
    whole, strong = v["whole matrix"], v["strong part"]
    print(
        f"\nglobal solve on the same matrix ({v['unknowns']} unknowns, {v['nnz per row']:.1f} entries a row, "
        f"strong part {v['strong nnz per row']:.1f}), best of {1 if quick else 3} alternated:\n"
        f"  AMG on the whole matrix {whole[0]:.2f} s ({whole[1]} it), on its strong part {strong[0]:.2f} s "
        f"({strong[1]} it): {whole[0] / strong[0]:.2f}x"
    )
    stop, full = v["give up, stagnation stop"], v["give up, 600 iterations"]
    print(
        f"  a system AMG-GMRES does not solve ({v['hard unknowns']} unknowns): gives up after {stop[0]:.2f} s "
        f"with the stagnation stop ({stop[1]}), {full[0]:.2f} s without ({full[1]}): {full[0] / stop[0]:.1f}x"
    )
    report.figure("AMG on the whole matrix", whole[0], "s", f"{whole[1]} iterations")
    report.figure("AMG on the strong part", strong[0], "s", f"{strong[1]} iterations")
    report.figure("AMG: whole matrix / strong part", whole[0] / strong[0], "x", "alternated on the same matrix")
    report.figure("give up with the stagnation stop", stop[0], "s", f"{v['hard unknowns']} unknowns: {stop[1]}")
    report.figure("give up after 600 iterations", full[0], "s", full[1])
    report.figure("give up: 600 iterations / stagnation stop", full[0] / stop[0], "x")
