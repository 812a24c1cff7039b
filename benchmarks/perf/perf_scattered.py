"""Local fits on scattered nodes beside a uniform grid's at the same count, in one run.

poisson2d's uniform grid of about 10^5 nodes and the same grid with its interior nodes moved by up
to 0.2 spacings (no two nodes then share a neighbour pattern), for DTM-III and DTM-IV at order 4:
the local work (kernel, local solves, assembly: ``discretise``'s timings), the variants alternated
over ``rounds`` rounds, best of them; DTM-IV's scattered fits also by the normal equations
(``local_solve="normal"``: Cholesky, QR for ill-conditioned nodes) beside the default QR, and where
numba is installed by the compiled normal equations (``local_solve="compiled"``: one compiled pass
per node), with numba's import and the kernel's compile time (a fresh disk cache, then the warm
one), each in a fresh process; the grid and the scattered nodes also with the assembly's rows sorted by
SciPy's ``csr_sort_indices`` (``assembly.ROWS_IN_ORDER = False``) beside the rows written in
column order (the default), the assemblies' ratio printed (each its best round). The arithmetic
floor of a per-node fit beside them: forming one normal matrix ``D^T D`` per node at the
machine's batched matmul rate, and writing one operator per node into fresh memory; beside the
compiled fit, its kernel's arithmetic per node counted from its loops against that floor's, and the
bytes of operator it writes and the assembly reads back. Then the
least-squares algebra alone on random
designs of DTM-IV's shape: the normal equations, the default QR, and QR with the condition from the
singular values of R (the formulation the 1-norm condition replaced).
Also on the scattered nodes, side by side: the runtime's ``monomials`` (one plane per monomial)
against the whole-plane ``np.take`` formulation it replaced, on the same offsets (the same values,
checked). Target: scattered nodes' fits cost at
most twice a grid's per node at the same count.

    .venv/bin/python benchmarks/run.py perf_scattered [--set nodes=100000] [--set rounds=2]
"""

from __future__ import annotations

import cProfile
import os
import pstats
import subprocess
import sys
import tempfile
import time

import numpy as np
from threadpoolctl import threadpool_limits

from benchmarks.suite import Report
from dtmgen import SolveOptions
from dtmgen.codegen.cache import cached_module
from dtmgen.runtime import assembly, jittered_grid, threads
from dtmgen.runtime.local import ScaledBasis
from dtmgen.runtime.local_algebra import least_squares_pseudo_inverse, pattern_batches
from dtmgen.runtime.methods import compiled_fit
from dtmgen.runtime.monomials import monomials
from dtmgen.runtime.neighbours import support_offsets
from dtmgen.runtime.solver import discretise, prepare
from dtmgen.scene import load_scene

QUICK = "2 x 10^3 nodes instead of 10^5, one round; the monomials at those nodes, one repeat"
#: Scattered nodes' fits cost at most this many times a grid's per node at the same count.
SCATTERED_OVER_GRID = 2.0


def take_planes(offsets, derivative, exponents, order):
    """The monomials as they were: every power of an axis tabled, whole planes taken."""
    out = None
    for axis, (offset, count) in enumerate(zip(offsets, derivative, strict=True)):
        powers = exponents[:, axis]
        table = np.empty((order + 1,) + offset.shape)
        table[0] = 1.0
        for k in range(1, order + 1):
            table[k] = table[k - 1] * offset
        term = np.take(table, np.maximum(powers - count, 0), axis=0)
        if count:
            factor = np.ones(len(exponents))
            for j in range(count):
                factor = factor * (powers - j)
            term *= factor.reshape((-1,) + (1,) * offset.ndim)
        out = term if out is None else np.multiply(out, term, out=out)
    return np.moveaxis(out, 0, -1)


#: The stages of the local work, as ``discretise`` times them.
STAGES = ("kernel", "local_solve", "assembly")


def local_work(setup, parts: dict | None = None, rows_in_order: bool = True) -> float:
    """The local work's seconds; ``parts`` receives each stage's. ``rows_in_order=False``: the
    assembly's rows left to SciPy's row sort (``assembly.ROWS_IN_ORDER``) instead of written in
    column order."""
    assembly.ROWS_IN_ORDER = rows_in_order
    try:
        t = discretise(setup.scene, setup=setup).timings
    finally:
        assembly.ROWS_IN_ORDER = True
    if parts is not None:
        parts.update({stage: t[stage] for stage in STAGES})
    return sum(t[stage] for stage in STAGES)


#: The local work's stages in one thread, each the profiled cumulative time of the functions named
#: (module path, function): the supports' offsets, the kernel's values, the search for shared
#: patterns (and a grid's mirror classes), the fits (factorisations, operators and the known part,
#: the kernel's values left out), of which the known part's products, the assembly of the rows, and
#: the row scaling and dropping of negligible entries after it.
STAGE_FUNCTIONS = {
    "supports' offsets": [("runtime/neighbours.py", "support_offsets")],
    "kernel values": [("runtime/local.py", "__call__")],
    "pattern search": [
        ("runtime/local.py", "_distinct_patterns"),
        ("runtime/local.py", "_lattice_patterns"),
        ("runtime/symmetry.py", "pattern_classes"),
    ],
    "fits": [("runtime/methods/least_squares.py", "fit")],
    "  of which known part": [("runtime/methods/base.py", "known_offset")],
    "assembly": [("runtime/assembly.py", "assemble")],
    "row scaling, negligible": [
        ("runtime/solver.py", "equilibrate_rows"),
        ("runtime/negligible.py", "drop_negligible"),
    ],
}
#: The rest of the local fits (the blocks' bookkeeping, neighbour counts, the radius check): what
#: ``local_fits`` takes beyond the stages above it.
REST = "other local-fit work"


def stage_split(setup) -> dict[str, float]:
    """The local work of ``setup`` in one thread (the pool's helpers off), profiled: seconds per
    stage (:data:`STAGE_FUNCTIONS`, the fits without the kernel values inside them, and
    :data:`REST`), and ``total`` (``discretise``'s kernel, local solves and assembly)."""
    helpers, threads.HELPERS = threads.HELPERS, 0
    profile = cProfile.Profile()
    try:
        profile.enable()
        t = discretise(setup.scene, setup=setup).timings
        profile.disable()
    finally:
        threads.HELPERS = helpers
    cumulative = {}
    for (filename, _, name), row in pstats.Stats(profile).stats.items():
        key = (filename.replace(os.sep, "/"), name)
        cumulative[key] = cumulative.get(key, 0.0) + row[3]

    def seconds(functions):
        return sum(t for (f, n), t in cumulative.items() for path, name in functions if f.endswith(path) and n == name)

    out = {stage: seconds(functions) for stage, functions in STAGE_FUNCTIONS.items()}
    out["fits"] -= out["kernel values"]  # the kernel is evaluated inside the fits
    fitting = seconds([("runtime/local.py", "local_fits")])
    out[REST] = fitting - out["supports' offsets"] - out["kernel values"] - out["pattern search"] - out["fits"]
    out["total"] = sum(t[stage] for stage in STAGES)
    return out


def kernel_groups(setup, groups=(1, 8), repeats: int = 5) -> dict[int, float]:
    """The compiled kernel alone on the first batch of ``setup``'s patterns (every node its own,
    with its known part's offsets), compiled with each of ``groups`` patterns side by side
    (``compiled_kernel(group)``; 1: one pattern at a time), alternated, best of ``repeats``:
    seconds a node of the calling thread's CPU time."""
    captured = []
    kernel, public = compiled_fit.compiled_kernel(), compiled_fit.compiled_kernel

    def capture(*args):
        if not captured:
            captured.append([a.copy() if isinstance(a, np.ndarray) else a for a in args])
        return kernel(*args)

    compiled_fit.compiled_kernel = lambda: capture
    try:
        discretise(setup.scene, setup=setup)
    finally:
        compiled_fit.compiled_kernel = public
    args = captured[0]
    variants = {group: compiled_fit.compiled_kernel(group) for group in groups}
    for fit in variants.values():
        fit(*args)  # compiled here, not timed
    best = dict.fromkeys(groups, np.inf)
    for _ in range(repeats):
        for group, fit in variants.items():
            start = time.thread_time()
            fit(*args)
            best[group] = min(best[group], (time.thread_time() - start) / len(args[0]))
    return best


def normal_matrix_floor(count: int, rows: int, unknowns: int, repeats: int = 3) -> tuple[float, float]:
    """The arithmetic floor of a per-node fit: forming one normal matrix ``D^T D`` per node (``count``
    designs ``rows x unknowns``, ``2 rows unknowns^2`` flops each) by numpy's batched matmul, in the
    fits' batches (local_algebra.pattern_batches). Returns (seconds, GFlop/s), best of ``repeats``."""
    design = np.random.default_rng(0).standard_normal((count, rows, unknowns))
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        for batch in pattern_batches(count, rows * unknowns):
            d = design[batch]
            d.transpose(0, 2, 1) @ d
        best = min(best, time.perf_counter() - start)
    return best, 2.0 * rows * unknowns**2 * count / best / 1e9


def operator_write_floor(count: int, rows: int, unknowns: int, repeats: int = 3) -> float:
    """The memory floor of per-node fits: writing one ``unknowns x rows`` operator per node into a
    fresh array (its pages touched the first time, as every ``discretise`` does), best of ``repeats``."""
    row = np.ones((1, unknowns, rows))
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        out = np.empty((count, unknowns, rows))
        np.multiply(row, 2.0, out=out)
        best = min(best, time.perf_counter() - start)
        del out
    return best


def compiled_costs(basis: ScaledBasis, width: int) -> tuple[float, int, int]:
    """The compiled kernel's arithmetic per node on a support of ``width`` neighbours (counted from
    its loops: the monomials and the known part at the neighbours, the weighted design, half of
    ``C = D^T D``, the operator rows ``C^-1 D^T``, their scaling, write and offset; the factorisation's
    ``k^3`` terms left out), and the bytes of operator it writes and the assembly's interior rows
    (one free coefficient each) read back."""
    slots = -(-width // compiled_fit.LANES) * compiled_fit.LANES
    fields, n_e, k = basis.reduction.shape
    rows = slots * fields
    order = int(np.max(basis.exponents))
    monomials = slots * (n_e + basis.exponents.shape[1] * order)
    known = 0 if basis.known is None else 2 * n_e * rows
    design = 2 * int(np.count_nonzero(basis.reduction)) * slots + 2 * k * rows
    normal = k * (k + 1) * rows
    operator = 2 * k * k * rows + 4 * k * rows
    return float(monomials + known + design + normal + operator), 8 * k * width * fields, 8 * width * fields


def qr_with_singular_values(design: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The least-squares algebra as it was: QR, the condition from the singular values of R, and
    ``inv(R) Q^T`` (every node well conditioned)."""
    q, r = np.linalg.qr(design)
    s = np.linalg.svd(r, compute_uv=False)
    return np.linalg.inv(r) @ q.transpose(0, 2, 1), s[:, 0] / s[:, -1]


def algebra_alone(count: int, rows: int, unknowns: int, repeats: int = 3) -> dict[str, float]:
    """The pseudo-inverses and conditions alone of ``count`` random ``rows x unknowns`` designs, in
    the fits' batches, by each formulation, alternated, best of ``repeats`` (seconds)."""
    design = np.random.default_rng(1).standard_normal((count, rows, unknowns))
    solves = {
        "normal": lambda d: least_squares_pseudo_inverse(d, "normal"),
        "qr": lambda d: least_squares_pseudo_inverse(d, "qr"),
        "qr, singular values of R": qr_with_singular_values,
    }
    best = dict.fromkeys(solves, np.inf)
    for _ in range(repeats):
        for name, solve in solves.items():
            start = time.perf_counter()
            for batch in pattern_batches(count, rows * unknowns):
                solve(design[batch])
            best[name] = min(best[name], time.perf_counter() - start)
    return best


#: The variants timed per method: the grid and the scattered nodes by the default local solve (QR);
#: for DTM-IV also the scattered nodes by the normal equations (``local_solve="normal"``: Cholesky,
#: QR for ill-conditioned nodes) and, where numba is installed, by the compiled normal equations
#: (``local_solve="compiled"``). DTM-III's moment systems take no local_solve.
VARIANTS = {
    "dtm3": ("grid", "scattered"),
    "dtm4": ("grid", "scattered", "scattered normal") + (("scattered compiled",) if compiled_fit.available() else ()),
}
#: Beside them, for DTM-IV: the grid and the scattered nodes by the default local solve with the
#: assembly's rows sorted by SciPy (``assembly.ROWS_IN_ORDER = False``) instead of written in order.
SCIPY_SORTED = {"grid, SciPy's row sort": "grid", "scattered, SciPy's row sort": "scattered"}

#: Run in a fresh process: numba's import, then the compiled kernel's first fit (its compilation,
#: or its load from numba's disk cache where that is warm), seconds.
COMPILE_PROBE = """
import time
start = time.perf_counter()
import numba
imported = time.perf_counter() - start
import numpy as np
from dtmgen.codegen.cache import cached_module
from dtmgen.runtime.local import ScaledBasis
from dtmgen.runtime.methods import compiled_fit
basis = ScaledBasis.from_module(cached_module("poisson2d", 4), 0.01)
k, e = basis.n_free, len(basis.exponents)
off, weight = np.random.default_rng(0).uniform(-1, 1, (2, 30, 2)), np.ones((2, 30))
start = time.perf_counter()
compiled_fit.compiled_kernel()(off, weight, np.ascontiguousarray(basis.exponents, dtype=np.int64),
    np.ascontiguousarray(basis.reduction), np.ones((1, k)), False, 100.0, np.empty((2, k, 30, 1)), np.empty(2),
    1, np.empty((2, k, 1, e)), np.empty((1, 1, 1)), np.empty((1, 1)), np.empty((1, 1)))
print(imported, time.perf_counter() - start)
"""


def compile_times() -> dict[str, float]:
    """numba's import and the compiled kernel's first call with a fresh disk cache (compiling it)
    and then with that cache warm, each in a fresh process (seconds)."""
    with tempfile.TemporaryDirectory(prefix="numba-cache-") as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        runs = []
        for _ in range(2):
            out = subprocess.run(
                [sys.executable, "-c", COMPILE_PROBE], env=env, capture_output=True, text=True, check=True
            )
            runs.append([float(x) for x in out.stdout.split()])
    return {"import numba": min(r[0] for r in runs), "compile, fresh cache": runs[0][1], "load, warm cache": runs[1][1]}


def stage_table(report: Report, name: str, runs: dict, rounds: int, count: int) -> None:
    """The local work's stages (:func:`stage_split`) of the grid and the scattered nodes (by the
    default QR and, where numba is installed, compiled) in one thread, alternated over ``rounds``
    rounds, each variant's best round (by its total); per node against the grid's; then the
    compiled kernel with its patterns one at a time against groups of eight."""
    keys = [key for key in ("grid", "scattered", "scattered compiled") if key in runs]
    best: dict[str, dict[str, float]] = {}
    for _ in range(rounds):
        for key in keys:
            split = stage_split(runs[key])
            if key not in best or split["total"] < best[key]["total"]:
                best[key] = split
    grid_nodes = runs["grid"].nodes.count
    stages = [*STAGE_FUNCTIONS, REST, "total"]
    print(f"  stages in one thread, seconds (best of {rounds}; per node over the grid's in brackets, load {load()})")
    print(f"  {'stage':<26}" + "".join(f"{key + ' ' * 9:>21}" for key in keys))
    for stage in stages:
        cells = []
        for key in keys:
            t = best[key][stage]
            grid = best["grid"][stage] * count / grid_nodes
            cells.append(f"{t:>9.3f}" + (f" ({t / grid:>5.1f}x)" if key != "grid" and grid > 1e-4 else " " * 9))
        print(f"  {stage:<26}" + "".join(f"{c:>21}" for c in cells))
        for key in keys:
            report.figure(f"{name}: one thread, {key}: {stage.strip()}", best[key][stage], "s", "profiled, best round")
    if "scattered compiled" in runs:
        groups = kernel_groups(runs["scattered compiled"], repeats=max(3, rounds))
        print(
            "  compiled kernel alone, one batch, CPU time a node: patterns one at a time "
            f"{groups[1] * 1e6:.2f} us, in groups of {compiled_fit.GROUP} {groups[8] * 1e6:.2f} us: "
            f"{groups[8] / groups[1]:.2f}x (load {load()})"
        )
        report.figure("compiled kernel: groups of eight / one pattern at a time", groups[8] / groups[1], "x")


def load() -> str:
    """The one-minute load average, for the figures beside it."""
    return f"{os.getloadavg()[0]:.1f}"


def run(report: Report, *, nodes: int = 100_000, rounds: int = 2) -> None:
    """``nodes``: about how many grid nodes; ``rounds``: alternated rounds, best of them."""
    rounds = 1 if report.quick else rounds
    nodes = 2_000 if report.quick else nodes
    scene = load_scene("poisson2d")
    spacing = 0.0127 * (224_360 / nodes) ** 0.5  # poisson2d's box holds 224 360 grid nodes at 0.0127
    scattered_nodes = jittered_grid(scene, spacing, 0.2)
    print(f"\nlocal work (kernel + local solves + assembly), poisson2d order 4, seconds, best of {rounds}")
    print(
        f"{'method':<8}{'nodes':>8}{'grid':>8}{'scattered':>11}{'normal':>8}{'compiled':>10}{'ratio':>7}"
        f"{'D^T D':>8}{'GFlop/s':>9}{'written':>9}{'scattered/floors':>18}"
    )
    setups = {}
    for method, variants in VARIANTS.items():
        runs = {
            "grid": prepare(scene, SolveOptions(method=method, order=4, spacing=spacing)),
            "scattered": prepare(scene, SolveOptions(method=method, order=4), nodes=scattered_nodes),
        }
        for variant in variants[2:]:
            runs[variant] = prepare(
                scene, SolveOptions(method=method, order=4, local_solve=variant.split()[1]), nodes=scattered_nodes
            )
        if method == "dtm4":
            runs.update({key: runs[of] for key, of in SCIPY_SORTED.items()})
        setups[method] = runs["scattered"]
        best, split, assembled = dict.fromkeys(runs, np.inf), {}, dict.fromkeys(runs, np.inf)
        for setup in runs.values():  # the kernel's derivatives and the module cached, numba's kernel loaded: not timed
            local_work(setup)
        for _ in range(rounds):
            for key, setup in runs.items():
                parts: dict[str, float] = {}
                if (seconds := local_work(setup, parts, key not in SCIPY_SORTED)) < best[key]:
                    best[key], split[key] = seconds, parts
                assembled[key] = min(assembled[key], parts["assembly"])  # the assembly's own best round
        scattered = runs["scattered"]
        count, width = scattered.neighbours.index.shape
        unknowns = ScaledBasis.from_module(scattered.module, scattered.h).n_free
        floor, rate = normal_matrix_floor(count, width, unknowns, 1 if report.quick else 3)
        written = written_s = operator_write_floor(count, width, unknowns, 1 if report.quick else 3)
        ratio = best["scattered"] / best["grid"] * runs["grid"].nodes.count / count  # per node
        by_normal = f"{best['scattered normal']:>8.3f}" if "scattered normal" in best else f"{'-':>8}"
        by_compiled = f"{best['scattered compiled']:>10.3f}" if "scattered compiled" in best else f"{'-':>10}"
        print(
            f"{method:<8}{runs['grid'].nodes.count:>8}{best['grid']:>8.3f}{best['scattered']:>11.3f}{by_normal}"
            f"{by_compiled}"
            f"{ratio:>7.1f}{floor:>8.3f}{rate:>9.1f}{written:>9.3f}{best['scattered'] / (floor + written):>18.1f}",
            flush=True,
        )
        name = f"poisson2d {method} order 4"
        report.figure(f"{name}: nodes", runs["grid"].nodes.count, "", f"scattered: {count}")
        report.figure(
            f"{name}: grid local work", best["grid"], "s", f"kernel, local solves, assembly; best of {rounds}"
        )
        report.figure(f"{name}: scattered local work", best["scattered"], "s", f"best of {rounds}")
        if "scattered normal" in best:
            report.figure(
                f"{name}: scattered local work by the normal equations",
                best["scattered normal"],
                "s",
                "local_solve='normal'",
            )
            report.figure(
                f"{name}: scattered local work, normal / default QR", best["scattered normal"] / best["scattered"], "x"
            )
        if "scattered compiled" in best:
            compiled = best["scattered compiled"]
            report.figure(f"{name}: scattered local work by the compiled fit", compiled, "s", "local_solve='compiled'")
            report.figure(f"{name}: scattered local work, compiled / default QR", compiled / best["scattered"], "x")
            report.figure(f"{name}: scattered local work, compiled / normal", compiled / best["scattered normal"], "x")
            compiled_ratio = compiled / best["grid"] * runs["grid"].nodes.count / count
            report.figure(f"{name}: local work per node, scattered compiled / grid", compiled_ratio, "x")
            report.target(
                f"{name}: local work per node, scattered compiled / grid",
                "<=",
                SCATTERED_OVER_GRID,
                "scattered fits by the compiled kernel at most twice a lattice's per node",
            )
            basis = ScaledBasis.from_module(scattered.module, scattered.h)
            flops, written_bytes, read = compiled_costs(basis, width)
            floor_flops = 2.0 * width * basis.n_free**2
            fit = split["scattered compiled"]
            print(
                f"  compiled kernel, per node: {flops:.0f} flops ({flops / floor_flops:.1f}x the D^T D floor's "
                f"{floor_flops:.0f}), {written_bytes} bytes of operator written, {read} read back by the assembly's "
                f"interior rows; kernel + local_solve {fit['kernel']:.3f} + {fit['local_solve']:.3f} s against "
                f"the floors' {floor:.3f} + {written_s:.3f} s"
            )
            report.figure(f"{name}: compiled kernel flops per node", flops, "", f"{flops / floor_flops:.2f}x the floor")
            report.figure(f"{name}: compiled kernel flops / D^T D floor's", flops / floor_flops, "x", "counted")
        elif method == "dtm4":
            print("(local_solve='compiled' not timed: numba is not installed; pip install 'dtmgen[fast]')")
        if method == "dtm4":  # where the local work goes, each variant's best round
            for key, parts in split.items():
                print(f"  {key:<28}" + ", ".join(f"{stage} {parts[stage]:.3f}" for stage in STAGES))
                for stage in STAGES:
                    report.figure(f"{name}: {key}: {stage}", parts[stage], "s", "the best round's split")
            for key, of in SCIPY_SORTED.items():
                ratio_sort = assembled[of] / assembled[key]
                print(
                    f"  assembly, {of}: rows in order {assembled[of]:.3f} s, SciPy's row sort {assembled[key]:.3f} s, "
                    f"{ratio_sort:.2f}x (each its best round)"
                )
                figure = f"{name}: {of} assembly, rows in order / SciPy's row sort"
                report.figure(figure, ratio_sort, "x", "each its best round")
        if method == "dtm4":
            stage_table(report, name, runs, rounds, count)
        report.figure(f"{name}: local work per node, scattered / grid", ratio, "x", "side by side in one run")
        report.figure(
            f"{name}: floor, one normal matrix per node",
            floor,
            "s",
            f"{count} designs {width} x {unknowns}, batched matmul at {rate:.1f} GFlop/s",
        )
        report.figure(
            f"{name}: floor, one operator per node written", written_s, "s", f"{count} x {unknowns} x {width} doubles"
        )
        floors = floor + written_s
        report.figure(f"{name}: scattered local work / floors", best["scattered"] / floors, "x", "both floors")
        report.figure(
            f"{name}: floors / grid local work", floors / best["grid"], "x", "the floors alone against the grid"
        )
        report.target(
            f"{name}: local work per node, scattered / grid",
            "<=",
            SCATTERED_OVER_GRID,
            "scattered fits at most twice a lattice's per node",
        )
    print(
        "(target: scattered within 2x of the grid per node; floors: forming D^T D per node alone, writing one "
        "operator per node alone)"
    )
    if compiled_fit.available():
        times = compile_times()
        print("numba, each in a fresh process: " + ", ".join(f"{k} {t:.2f} s" for k, t in times.items()))
        for key, t in times.items():
            report.figure(f"compiled fit: {key}", t, "s", "a fresh process; the kernel's first call on two patterns")
    s = setups["dtm4"]
    count, width = s.neighbours.index.shape
    unknowns = ScaledBasis.from_module(s.module, s.h).n_free
    alone = algebra_alone(count, width, unknowns, 1 if report.quick else 3)
    print(
        f"least-squares algebra alone, {count} designs {width} x {unknowns}: "
        + ", ".join(f"{name} {t:.3f} s ({t / count * 1e6:.2f} us/node)" for name, t in alone.items())
    )
    for name, t in alone.items():
        report.figure(f"least-squares algebra alone: {name}", t, "s", f"{count} designs {width} x {unknowns}")
    report.figure("least-squares algebra alone: qr / normal", alone["qr"] / alone["normal"], "x")
    report.figure(
        "least-squares algebra alone: qr with singular values / normal",
        alone["qr, singular values of R"] / alone["normal"],
        "x",
    )

    module = cached_module("poisson2d", 4)
    s = setups["dtm4"]
    columns = np.ascontiguousarray(s.nodes.points.T)
    count = min(len(s.nodes.points), 50_000)
    offsets = support_offsets(columns, s.neighbours.index[:count], slice(0, count)) / s.h
    planes = list(np.moveaxis(offsets, -1, 0))
    times = {"planes": np.inf, "take": np.inf}
    with threadpool_limits(1):
        for _ in range(1 if report.quick else 3):
            for key in ("take", "planes"):
                start = time.perf_counter()
                for derivative in ((0, 0), (1, 0), (0, 2)):
                    if key == "planes":
                        got = monomials(module.EXPONENTS, offsets, derivative)
                    else:
                        got = take_planes(planes, derivative, module.EXPONENTS, module.ORDER)
                times[key] = min(times[key], time.perf_counter() - start)
    same = all(
        np.array_equal(monomials(module.EXPONENTS, offsets, d), take_planes(planes, d, module.EXPONENTS, module.ORDER))
        for d in ((0, 0), (1, 0), (0, 2))
    )
    del got
    print(
        f"monomials at {count} nodes x {offsets.shape[1]} neighbours, three derivatives: one plane per "
        f"monomial {times['planes']:.3f} s, whole planes taken {times['take']:.3f} s: "
        f"{times['take'] / times['planes']:.1f}x, values {'identical' if same else 'DIFFERENT'}"
    )
    where = f"{count} nodes x {offsets.shape[1]} neighbours, three derivatives"
    report.figure("monomials, one plane per monomial", times["planes"], "s", where)
    report.figure("monomials, whole planes taken", times["take"], "s", where)
    report.figure("monomials: whole planes / one plane per monomial", times["take"] / times["planes"], "x")
    report.figure("monomials: values identical", float(same), "", "1: the same values")
    report.target("monomials: values identical", ">=", 1, "the two formulations give the same values", also_quick=True)
