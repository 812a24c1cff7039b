"""Warm small solves in process: where a 171-, a 312- and a 629-node poisson2d solve (dtm4, orders
6 and 8, rho 5, or ``--set rho=R``) spend their time, and with ``--set baseline=PATH`` the same
beside another checkout.

Each case is solved ``repeats`` times in one process after two warm-up solves (module cache, kernel
derivatives and compiled scene warm); the figures are the fastest call's stages (``result.timings``),
the wall time fem_compare times (``total`` less scene loading and code generation), the part of it
outside the local fits (less ``local_solve``, the fits' own stage), the functions of :data:`INNER`
(the consistency self-check of the fits, ``check``: inside ``total``, before the global solve, which
a large solve makes without the supports, part of ``rest``; inside ``local_solve``, a grid's
distinct patterns, ``patterns``, their mirror classes, ``classes``, and the pseudo-inverses of the
weighted designs, ``pinv``, the fits' algebra) and the whole library call (with the result's
checks after ``total``: the L2 error, the method's range). Then a cProfile of ``repeats`` solves of the 629-node
order-6 case lists the functions of most own time.

With ``--set baseline=PATH``, ``PATH`` a checkout of another commit (``git archive COMMIT | tar -x
-C /tmp/base``), each case runs in fresh processes alternating between the two checkouts,
``rounds`` times, and each figure is the least over the rounds: both see the machine as it is
then. docs/benchmarks.md's "Start-up and small solves" table is such a run.

``--set allocator=keep`` runs each process with dtmgen's allocator setting
(:func:`dtmgen.runtime.allocator.keep_freed_memory`, which the ``dtmgen`` command makes): freed arrays
are reused instead of mapped afresh, as they are in fem_compare's process, whose larger solves have
raised glibc's thresholds by the time its small ones run. The default, ``system``, is a library
call's process as it starts, whose small solves pay each temporary's page faults again.
"""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmarks.common.checkouts import checkouts
from benchmarks.suite import Report

QUICK = "the 171-node order-6 case, 5 solves, no baseline, no profile"
#: (order, spacing): 171 nodes at spacing 1/2, 312 at 4/11 (fem_compare's 1e-4 % solve at order 8), 629 at 1/4.
CASES = ((6, 0.5), (6, 4 / 11), (6, 0.25), (8, 0.5), (8, 4 / 11), (8, 0.25))
#: The stages of ``result.timings``, in the order they run.
STAGES = ("neighbours", "kernel", "local_solve", "assembly", "solve")
#: Functions timed inside each solve, by the name of their column: the consistency self-check (inside
#: ``total``, part of "rest") and two parts of the local fits (``local_solve``): the bookkeeping of the
#: shared patterns (a grid's distinct patterns and their mirror classes) and the fits' algebra (the
#: pseudo-inverses of the weighted designs: QR or Cholesky, the triangular inverse, the products).
INNER = {
    "check": ("dtmgen.runtime.solver", "fit_consistency"),
    "patterns": ("dtmgen.runtime.local", "_lattice_patterns"),
    "classes": ("dtmgen.runtime.local", "pattern_classes"),
    "pinv": ("dtmgen.runtime.methods.least_squares", "least_squares_pseudo_inverse"),
}
PROFILED = (6, 0.25)
TOP = 14


def _options(order: int, spacing: float, rho: float = 5.0):
    from dtmgen import SolveOptions

    return SolveOptions(method="dtm4", order=order, spacing=spacing, kernel="rsgf", rho=rho)


def measure(cases, repeats: int, rho: float = 5.0) -> dict:
    """The fastest of ``repeats`` warm solves of each case, in this process: its stages, the wall
    fem_compare times, that wall outside the fits and the whole call (milliseconds)."""
    import time

    from dtmgen.runtime import LocalSystemError, solve

    # seconds inside each solve (summed over its calls) of the functions of INNER, patched here
    spent = {name: 0.0 for name in INNER}
    patched = []
    for name, (module_name, attribute) in INNER.items():
        module = importlib.import_module(module_name)
        original = getattr(module, attribute)

        def timed(*args, _original=original, _name=name, **kwargs):
            start = time.perf_counter()
            try:
                return _original(*args, **kwargs)
            finally:
                spent[_name] += time.perf_counter() - start

        setattr(module, attribute, timed)
        patched.append((module, attribute, original))
    out = {}
    for order, spacing in cases:
        options = _options(order, spacing, rho)
        try:
            for _ in range(2):
                solve("poisson2d", options)
        except LocalSystemError as exc:  # a support too small for the order here (rho 4 at order 8, spacing 1/2)
            out[f"{order},{spacing}"] = {"refused": str(exc)[:80]}
            continue
        best: dict | None = None
        for _ in range(repeats):
            for name in spent:
                spent[name] = 0.0
            start = time.perf_counter()
            result = solve("poisson2d", options)
            call = time.perf_counter() - start
            t = result.timings
            wall = t["total"] - t["scene"] - t["generate"]
            row = {stage: t.get(stage, 0.0) * 1e3 for stage in STAGES}
            row.update(
                **{name: seconds * 1e3 for name, seconds in spent.items()},
                wall=wall * 1e3,
                outside_fits=(wall - t["local_solve"]) * 1e3,
                call=call * 1e3,
                after_total=(call - t["total"]) * 1e3,
            )
            row["rest"] = row["wall"] - sum(row[s] for s in STAGES)
            if best is None or row["wall"] < best["wall"]:
                best = {**row, "call": min(row["call"], best["call"]) if best else row["call"]}
            else:
                best["call"] = min(best["call"], row["call"])
            best["after_total"] = min(best["after_total"], row["after_total"])
            for name in spent:
                best[name] = min(best[name], row[name])
        best.update(nodes=int(result.nodes.count), error=float(result.l2_error_percent))
        out[f"{order},{spacing}"] = best
    for module, attribute, original in patched:
        setattr(module, attribute, original)
    return out


def profile(repeats: int, top: int = TOP, rho: float = 5.0) -> list[tuple[str, float, int]]:
    """The ``top`` functions of most own time over ``repeats`` warm solves of :data:`PROFILED`:
    ``(function, milliseconds per solve, calls per solve)``."""
    import cProfile
    import pstats

    from dtmgen.runtime import solve

    options = _options(*PROFILED, rho)
    solve("poisson2d", options)
    profiler = cProfile.Profile()
    profiler.enable()
    for _ in range(repeats):
        solve("poisson2d", options)
    profiler.disable()
    stats = pstats.Stats(profiler).stats
    rows = []
    for (path, line, name), (_, calls, own, _, _) in stats.items():
        where = Path(path)
        short = f"{where.parent.name}/{where.name}:{line}({name})" if line else name
        rows.append((short, own / repeats * 1e3, calls // repeats))
    return sorted(rows, key=lambda r: -r[1])[:top]


def _worker(
    source: Path, cache: str, repeats: int, cases, with_profile: bool, allocator: str = "system", rho: float = 5.0
) -> dict:
    """``measure`` (and ``profile``) in a fresh process running the checkout ``source``: this file
    is loaded by its path, so the other checkout needs only its ``dtmgen``; the process starts in
    ``source`` (``python -c`` puts its working folder first on the path)."""
    keep = "from dtmgen.runtime.allocator import keep_freed_memory; keep_freed_memory(); "
    code = (
        "import importlib.util, json; import dtmgen; "
        + (keep if allocator == "keep" else "")
        + f"spec = importlib.util.spec_from_file_location('small_solve_worker', {str(Path(__file__).resolve())!r}); "
        "m = importlib.util.module_from_spec(spec); spec.loader.exec_module(m); "
        f"out = {{'cases': m.measure({list(cases)!r}, {repeats}, {rho!r}), 'dtmgen': dtmgen.__file__}}; "
        f"out['profile'] = m.profile({repeats}, rho={rho!r}) if {with_profile} else []; print(json.dumps(out))"
    )
    env = {**os.environ, "PYTHONPATH": str(source), "DTMGEN_CACHE": cache}
    done = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, env=env, cwd=source)
    found = json.loads(done.stdout.strip().splitlines()[-1])
    if not Path(found["dtmgen"]).resolve().is_relative_to(Path(source).resolve()):
        raise RuntimeError(f"the worker for {source} imported {found['dtmgen']}")
    return found


def run(
    report: Report,
    *,
    baseline: str = "",
    repeats: int = 40,
    rounds: int = 3,
    allocator: str = "system",
    rho: float = 5.0,
) -> None:
    if allocator not in ("system", "keep"):
        raise ValueError(f"allocator is 'system' or 'keep', not {allocator!r}")
    cases = CASES[:1] if report.quick else CASES
    repeats = 5 if report.quick else repeats
    sources = checkouts(baseline, report.quick)
    rounds = 1 if report.quick else rounds
    results: dict[str, dict] = {label: {} for label in sources}
    profiles: dict[str, list] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(rounds):
            for label, source in sources.items():  # alternating: both see the machine as it is
                cache = os.path.join(tmp, label.replace(" ", "-"))
                profiled = r == rounds - 1 and not report.quick
                found = _worker(source, cache, repeats, cases, profiled, allocator, float(rho))
                for key, row in found["cases"].items():
                    if "refused" in row:
                        results[label][key] = row
                        continue
                    kept = results[label].setdefault(key, row)
                    for name, value in row.items():
                        if name not in ("nodes", "error"):
                            kept[name] = min(kept[name], value)
                    if kept["error"] != row["error"]:
                        raise AssertionError(f"{label}, case {key}: the error changed between runs")
                if found["profile"]:
                    profiles[label] = found["profile"]
    columns = (*STAGES, "rest", *INNER, "wall", "outside_fits", "after_total", "call")
    print(
        f"warm dtmgen.runtime.solve('poisson2d', dtm4, rho {float(rho):g}), allocator {allocator}, "
        f"fastest of {repeats} in each of {rounds} rounds, ms:"
    )
    print(f"{'case':<22}{'source':<15}" + "".join(f"{c:>13}" for c in columns) + "   error %")
    for key in results["this checkout"]:
        order, spacing = key.split(",")
        if any("refused" in results[label][key] for label in sources):
            print(f"p={order} h={float(spacing):.4g}: refused ({results['this checkout'][key].get('refused', '')})")
            continue
        for label in sources:
            row = results[label][key]
            name = f"p={order} {row['nodes']} nodes"
            print(f"{name:<22}{label:<15}" + "".join(f"{row[c]:13.3f}" for c in columns) + f"   {row['error']:.4e}")
            suffix = "" if label == "this checkout" else f" ({label})"
            for c in ("wall", "outside_fits", *INNER, "call"):
                report.figure(f"{name}: {c}{suffix}", row[c], "ms", f"fastest of {repeats} x {rounds}")
        if "baseline" in sources:
            mine, base = results["this checkout"][key], results["baseline"][key]
            if mine["error"] != base["error"]:
                report.note(
                    f"{key}: the error differs from the baseline's ({mine['error']:.6e} vs {base['error']:.6e})"
                )
            for c in ("wall", "outside_fits", "call"):
                report.figure(f"{name}: {c}, baseline / this checkout", base[c] / mine[c], "x")
    for label, rows in profiles.items():
        order, spacing = PROFILED
        print(f"\n{label}: cProfile of {repeats} solves, p={order} h={spacing}, own time per solve:")
        for function, ms, calls in rows:
            print(f"  {ms:8.3f} ms {calls:6d} calls  {function}")
