"""Side by side with FEM (scikit-fem P1-P4) and RBF-FD (treverhines-rbf) on poisson2d.

Same box [0, 4] x [0, 9], same source (-Lap T = 2 sin x cos y), same Dirichlet data, same error
measure: the relative L2 error in percent over the solution's nodal values (FEM: all Lagrange
degrees of freedom; meshless: all nodes). scikit-fem runs its fastest path found here
(:data:`FEM_SOLVER_OPTIONS`: its own quadrature, SuperLU with the minimum degree ordering). Times
are wall seconds of mesh/nodes + assembly + solve in this process, after a warm-up run of each
configuration (dtmgen: module cache warm; its ``total`` less scene loading and code generation,
:func:`_dtmgen_wall`: what a warm call finds cached is its generated module, compiled scene and
kernel derivatives, nothing of its node set or data, so every timed call makes its nodes,
supports, fits, matrix and factors anew; the fastest
configuration's whole library call is printed beside it, :func:`_dtmgen_call`).
Every family sweeps the same density of configurations: meshes of n x about 9/4 n squares (FEM,
each split into two triangles) and grids of spacing 4 / n (dtmgen and RBF-FD: n + 1 nodes along x,
about 9/4 n + 1 along y), with n = round(4 * 2^(k/2)) (:data:`SIZES`: 4, 6, 8, 11, 16, ..., a
factor of about sqrt(2) a step), so that no family's best configuration for a target falls between
two of its steps while another's does not. FEM runs every size up to :data:`FEM_DOF_LIMIT` degrees
of freedom, dtmgen (ssph, dtm3, dtm4 at orders 2-8; DTM-IV's orders 6 and 8 also on the smaller
supports of :data:`SMALLER_SUPPORTS`) every spacing down to 4 / :data:`FINEST`,
RBF-FD (degrees 2, 4, 6) from 4/8 down to the same.
For each target error the least time each family needs to reach it is reported; then each side's
fastest runs of each target (up to three, within twice the fastest's sweep time: :func:`candidates`)
are timed again in alternated rounds, and the ratio of the two sides' least times is the figure the
targets check (the sweep takes minutes, over which the machine's speed drifts, and one run's best
of three can miss a configuration by the noise alone).

Writes docs/figures/fem_compare.png and prints the tables that docs/benchmarks.md quotes. Needs
scikit-fem; the RBF-FD rows need treverhines-rbf (left out, with a note, where it is missing).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from benchmarks.suite import Report
from dtmgen import SolveOptions

QUICK = "FEM P1 and P2 on two meshes each, dtm4 at orders 4 and 6 on two spacings, RBF-FD degree 2 on two spacings"
PEERS = {"skfem": "scikit-fem"}
TARGETS = (1e-2, 1e-4, 1e-6)
#: The least FEM time over dtmgen's, at each target error: dtmgen at least this much faster.
SPEED_TARGETS = {1e-4: 20.0, 1e-6: 100.0}


#: Intervals along x (the box's side of 4) of every mesh and grid of the sweep, both families:
#: round(4 * 2^(k/2)), a factor of about sqrt(2) a step; the spacings 1, 1/2, ... 1/128 are among them.
SIZES = tuple(int(round(4 * 2 ** (k / 2))) for k in range(15))  # 4, 6, 8, 11, 16, 23, ..., 362, 512
#: DTM-IV's high orders also on smaller supports than rho 5, as a user trading accuracy for time
#: would try: fewer neighbours a fit, where the fits still pass their condition limit (rho 4 at
#: order 8 is refused on some spacings, and those runs are left out).
SMALLER_SUPPORTS = ((6, 4.5), (8, 4.0), (8, 4.5))
#: FEM meshes stop before this many degrees of freedom (the comparison is settled well before).
FEM_DOF_LIMIT = 400_000
#: The meshless grids go down to the spacing 4 / FINEST (1/32: 37 000 nodes).
FINEST = 128
#: scikit-fem's fastest path here: its direct solver (SciPy's SuperLU) with the minimum degree
#: ordering of ``A^T + A`` for these symmetric matrices (SuperLU's default, COLAMD, took P4's solve
#: about twice as long at 9 425 and 37 281 DOFs), on its default quadrature of order 2p (2p + 2
#: gave the same errors to four digits in 10-25 % more time); docs/benchmarks.md, "Side by side".
FEM_SOLVER_OPTIONS = {"permc_spec": "MMD_AT_PLUS_A"}


def exact(x, y):
    return np.sin(x) * np.cos(y)


def fem_runs(quick: bool) -> list[dict]:
    import skfem
    from skfem.helpers import dot, grad

    @skfem.BilinearForm
    def laplace(u, v, _):
        return dot(grad(u), grad(v))

    @skfem.LinearForm
    def load(v, w):
        return 2 * np.sin(w.x[0]) * np.cos(w.x[1]) * v

    elements = {1: skfem.ElementTriP1, 2: skfem.ElementTriP2, 3: skfem.ElementTriP3, 4: skfem.ElementTriP4}
    solver = skfem.solver_direct_scipy(**FEM_SOLVER_OPTIONS)
    sizes = {p: SIZES for p in elements}
    if quick:
        elements, sizes = {1: elements[1], 2: elements[2]}, {1: (8, 16), 2: (4, 8)}
    runs = []
    for p, element in elements.items():
        for n in sizes[p]:
            if (p * n + 1) * (p * int(9 / 4 * n) + 1) > FEM_DOF_LIMIT:
                break  # beyond this the comparison is settled and the direct solve needs minutes

            def run(n=n, element=element, p=p):
                start = time.perf_counter()
                mesh = skfem.MeshTri.init_tensor(np.linspace(0, 4, n + 1), np.linspace(0, 9, int(9 / 4 * n) + 1))
                basis = skfem.Basis(mesh, element())  # scikit-fem's own quadrature, of order 2p
                A = laplace.assemble(basis)
                b = load.assemble(basis)
                x_d = exact(*basis.doflocs)
                u = skfem.solve(*skfem.condense(A, b, x=x_d, D=basis.get_dofs()), solver=solver)
                wall = time.perf_counter() - start
                ref = exact(*basis.doflocs)
                return wall, 100 * np.linalg.norm(u - ref) / np.linalg.norm(ref), basis.N

            first = run()  # warm-up; repeat only the quick ones and keep the best
            wall, err, dofs = min([first, *(run() for _ in range(2 if first[0] < 2 else 0))], key=lambda t: t[0])
            runs.append(
                {
                    "family": f"FEM P{p}",
                    "size": dofs,
                    "time": wall,
                    "error": err,
                    "label": f"P{p} n={n}",
                    "again": lambda run=run: run()[0],
                }
            )
            print(f"FEM P{p} n={n:4d} dofs={dofs:8d} {wall:8.3f} s  {err:.3e} %", file=sys.stderr)
    return runs


def dtmgen_runs(quick: bool) -> list[dict]:
    from dtmgen.runtime import LocalSystemError, solve

    configs = []
    for method in ("dtm4",) if quick else ("ssph", "dtm3", "dtm4"):
        supports = ((4, 4.0), (6, 5.0)) if quick else ((2, 4.0), (4, 4.0), (6, 5.0), (8, 5.0))
        if method == "dtm4" and not quick:
            supports += SMALLER_SUPPORTS
        for order, rho in supports:
            for n in (4, 8) if quick else (n for n in SIZES if n <= FINEST):
                configs.append((method, order, rho, 4 / n))
    runs = []
    for method, order, rho, spacing in configs:
        kwargs = dict(method=method, order=order, spacing=spacing, kernel="rsgf", rho=rho)
        try:
            first = solve("poisson2d", SolveOptions(**kwargs))  # warm-up (module cache, kernel derivatives)
            repeats = 2 if first.timings["total"] < 2 else 1
            best = min(
                (solve("poisson2d", SolveOptions(**kwargs)) for _ in range(repeats)), key=lambda r: r.timings["total"]
            )
        except LocalSystemError:
            continue
        wall = _dtmgen_wall(best)
        runs.append(
            {
                "family": f"dtmgen {method}",
                "size": best.nodes.count,
                "time": wall,
                "error": best.l2_error_percent,
                "label": f"{method} p={order} h={spacing:.4g}"
                + (f" rho={rho:g}" if (order, rho) in SMALLER_SUPPORTS else ""),
                "again": lambda kwargs=kwargs: _dtmgen_wall(solve("poisson2d", SolveOptions(**kwargs))),
                "call": lambda kwargs=kwargs: _dtmgen_call(solve, kwargs),
            }
        )
        print(
            f"{method} p={order} rho={rho} h={spacing:.4g}: {best.nodes.count} nodes {wall:.3f} s "
            f"{best.l2_error_percent:.3e} %",
            file=sys.stderr,
        )
    return runs


def _dtmgen_wall(result) -> float:
    """A solve's wall seconds less its scene loading and code generation (the cache's)."""
    return result.timings["total"] - result.timings["generate"] - result.timings["scene"]


def _dtmgen_call(solve, kwargs: dict) -> float:
    """The wall seconds of the whole library call ``solve("poisson2d", options)``: the timed wall
    of :func:`_dtmgen_wall` with the scene's loading and the module cache's lookup before it and the
    result's checks after ``total`` (the L2 error against the exact solution, the method's range)."""
    start = time.perf_counter()
    solve("poisson2d", SolveOptions(**kwargs))
    return time.perf_counter() - start


#: Alternated rounds of the side-by-side timing of the fastest configurations of each target.
ROUNDS = 5
#: Each side's candidates for a target, timed again side by side: its fastest configurations that
#: reach the target (at most this many), within :data:`CANDIDATE_SPREAD` of its fastest sweep time.
CANDIDATES = 3
CANDIDATE_SPREAD = 2.0


def side_by_side(
    ours: list[dict], theirs: list[dict], rounds: int = ROUNDS
) -> tuple[dict, float, dict, float, float | None]:
    """Each side's candidate runs timed again in alternation, ``rounds`` rounds (all of one side's,
    then all of the other's, each round): both sides see the machine as it is then (its speed
    drifts over the minutes the sweep takes, and a sweep time is one best of three, so the fastest
    in the sweep need not be the fastest). A run with a ``call`` (dtmgen's whole library call) has
    it timed too, right after its ``again``. Returns each side's fastest candidate and its least
    time, and the least whole call of our fastest (None where it has none)."""
    times: dict[int, list[float]] = {id(r): [] for r in (*ours, *theirs)}
    calls: dict[int, list[float]] = {id(r): [] for r in ours if "call" in r}
    for _ in range(rounds):
        for r in (*ours, *theirs):
            times[id(r)].append(r["again"]())
            if id(r) in calls:
                calls[id(r)].append(r["call"]())
    mine = min(ours, key=lambda r: min(times[id(r)]))
    peer = min(theirs, key=lambda r: min(times[id(r)]))
    call = min(calls[id(mine)]) if id(mine) in calls else None
    return mine, min(times[id(mine)]), peer, min(times[id(peer)]), call


def candidates(runs: list[dict], families: list[str], target: float) -> list[dict]:
    """The fastest runs of ``families`` that reach ``target``: at most :data:`CANDIDATES`, each
    within :data:`CANDIDATE_SPREAD` of the fastest one's sweep time."""
    ok = sorted((r for r in runs if r["family"] in families and r["error"] <= target), key=lambda r: r["time"])
    return [r for r in ok[:CANDIDATES] if r["time"] <= CANDIDATE_SPREAD * ok[0]["time"]] if ok else []


def rbffd_runs(report: Report) -> list[dict]:
    try:
        from rbf.pde.fd import weight_matrix
    except ImportError as exc:
        print(f"treverhines-rbf not available ({exc}); RBF-FD rows left out", file=sys.stderr)
        report.note("RBF-FD rows left out: treverhines-rbf not installed")
        return []
    import scipy.sparse as sps
    import scipy.sparse.linalg as spla

    from dtmgen.runtime import uniform_grid
    from dtmgen.scene import load_scene

    scene = load_scene("poisson2d")
    runs = []
    quick = report.quick
    for spacing in (0.5, 0.25) if quick else (4 / n for n in SIZES if 8 <= n <= FINEST):
        for degree, stencil in ((2, 21),) if quick else ((2, 21), (4, 45), (6, 70)):

            def run(spacing=spacing, stencil=stencil, degree=degree):
                start = time.perf_counter()
                nodes = uniform_grid(scene, spacing=spacing)
                p = nodes.points
                inner = nodes.part < 0
                L = weight_matrix(p[inner], p, stencil, [[2, 0], [0, 2]], coeffs=[1.0, 1.0], phi="phs3", order=degree)
                n = len(p)
                A = sps.vstack([L, sps.eye(n, format="csr")[~inner]]).tocsr()
                order_rows = np.concatenate([np.flatnonzero(inner), np.flatnonzero(~inner)])
                A = A[np.argsort(order_rows)]
                b = np.where(inner, -2 * exact(*p.T), exact(*p.T))
                u = spla.spsolve(A.tocsc(), b)
                wall = time.perf_counter() - start
                ref = exact(*p.T)
                return wall, 100 * np.linalg.norm(u - ref) / np.linalg.norm(ref), n

            try:
                first = run()
                wall, err, n = min([first, *(run() for _ in range(2 if first[0] < 2 else 0))], key=lambda t: t[0])
            except Exception as exc:  # noqa: BLE001
                print(f"RBF-FD failed at h={spacing:.4g}, degree {degree}: {exc}", file=sys.stderr)
                continue
            runs.append(
                {
                    "family": "RBF-FD (phs3 + poly)",
                    "size": n,
                    "time": wall,
                    "error": err,
                    "label": f"deg {degree} h={spacing:.4g}",
                }
            )
            print(f"RBF-FD deg={degree} h={spacing:.4g}: {n} nodes {wall:.3f} s {err:.3e} %", file=sys.stderr)
    return runs


def least_time(runs: list[dict], family: str, target: float) -> dict | None:
    ok = [r for r in runs if r["family"] == family and r["error"] <= target]
    return min(ok, key=lambda r: r["time"]) if ok else None


def run(report: Report) -> None:
    runs = fem_runs(report.quick) + dtmgen_runs(report.quick) + rbffd_runs(report)
    families = sorted({r["family"] for r in runs}, key=lambda f: (not f.startswith("dtmgen"), f))
    print(f"{'family':<22}" + "".join(f" | {'to ' + format(t, 'g') + ' %':>28}" for t in TARGETS))
    for family in families:
        cells = []
        for t in TARGETS:
            best = least_time(runs, family, t)
            cells.append(f"{best['time']:8.3f} s ({best['label']})" if best else "not reached")
            note = best["label"] if best else "not reached"
            report.figure(f"{family}: least time to {t:g} %", best["time"] if best else None, "s", note)
        print(f"{family:<22}" + "".join(f" | {c:>28}" for c in cells))
    print()
    fem = [f for f in families if f.startswith("FEM")]
    ours = [f for f in families if f.startswith("dtmgen")]
    for t in TARGETS:
        mine, peers = candidates(runs, ours, t), candidates(runs, fem, t)
        best_ours, best_fem = (mine or [None])[0], (peers or [None])[0]
        name = f"at {t:g} %: scikit-fem's least time / dtmgen's"
        if best_ours and best_fem:
            rounds = 2 if report.quick else ROUNDS
            best_ours, ours_time, best_fem, fem_time, call_time = side_by_side(mine, peers, rounds)
            tried = ", ".join(r["label"] for r in mine) + " against " + ", ".join(r["label"] for r in peers)
            print(
                f"target {t:g} %: dtmgen {ours_time:.4f} s ({best_ours['label']}), scikit-fem {fem_time:.4f} s "
                f"({best_fem['label']}), timed again side by side: FEM / dtmgen = {fem_time / ours_time:.1f} "
                f"(candidates {tried})"
            )
            note = f"{best_fem['label']} against {best_ours['label']}, best of {rounds} alternated rounds"
            report.figure(name, fem_time / ours_time, "x", note)
            if call_time is not None:  # the whole library call, timed in the same rounds
                print(
                    f"  its whole library call (scene loading, module cache lookup, the result's checks after "
                    f"total): {call_time:.4f} s, FEM / dtmgen = {fem_time / call_time:.1f}"
                )
                report.figure(f"{name}, dtmgen's whole library call", fem_time / call_time, "x", note)
        else:
            report.figure(name, None, "x", "a side did not reach this error")
            ours_text = f"{best_ours['time']:.3f} s" if best_ours else "not reached"
            fem_text = f"{best_fem['time']:.3f} s" if best_fem else "not reached"
            print(f"target {t:g} %: dtmgen {ours_text}, scikit-fem {fem_text}")
        if t in SPEED_TARGETS:
            report.target(
                name, ">=", SPEED_TARGETS[t], f"dtmgen {SPEED_TARGETS[t]:g}x faster than scikit-fem's best element"
            )
    plot(runs, families, report.output_path("docs/figures/fem_compare.png"))


def pareto_front(runs: list[dict]) -> list[dict]:
    """The runs no other run of the list beats in both time and error, fastest first."""
    front = []
    for r in sorted(runs, key=lambda r: (r["time"], r["error"])):
        if not front or r["error"] < front[-1]["error"]:
            front.append(r)
    return front


def plot(runs, families, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5.4))
    for colour, family in enumerate(families):
        mine = [r for r in runs if r["family"] == family]
        front = pareto_front(mine)
        style = dict(color=f"C{colour}", ms=4)
        ax.plot(
            [r["time"] for r in mine],
            [r["error"] for r in mine],
            "o" if family.startswith("FEM") else "s",
            alpha=0.25,
            **style,
        )
        ax.plot(
            [r["time"] for r in front],
            [r["error"] for r in front],
            "o-" if family.startswith("FEM") else "s-",
            drawstyle="steps-post",
            lw=1.4,
            label=family,
            **style,
        )
    for t in TARGETS:
        ax.axhline(t, color="0.6", lw=0.8, ls=":")
        ax.annotate(
            f"target {t:g} %",
            (1, t),
            xycoords=("axes fraction", "data"),
            xytext=(-4, 2),
            textcoords="offset points",
            ha="right",
            va="bottom",
            fontsize=7,
            color="0.4",
        )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time per solve (s): nodes or mesh + assembly + solve, best of up to 3 warm runs")
    ax.set_ylabel("relative L2 error at the nodes / DOFs (%)")
    ax.set_title("poisson2d: each method's Pareto front (lines) over all its runs (faint points)", fontsize=10)
    ax.legend(fontsize=7, loc="lower left")
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
