"""The error estimate's effectivity (estimate / true error) on the shipped scenes and on scenes made
for it (jittered nodes, a curved domain, systems, the configurations that used to pass silently),
and its cost at 10^5 nodes: writes docs/estimates.md, its opening part and the sections it names,
and keeps every other section of the page where it is (the hand-written ones, and the time-dependent
table that benchmarks/studies/transient_effectivity.py writes between its markers).

Every row is one ``dtmgen.solve`` with its default error estimate (the larger difference from
DTM-IV solves of orders p + 1 and p + 2 on the same nodes, dtmgen/drivers/estimate.py). Run:
``.venv/bin/python benchmarks/run.py effectivity`` (about ten minutes on two cores).
"""

from __future__ import annotations

import math
import platform
import time

import numpy as np

import dtmgen
from benchmarks.suite import Report, write_page
from dtmgen import SolveOptions
from dtmgen.runtime import KernelError, LocalSystemError, NodeError, SolveError, jittered_grid

QUICK = "three cases at their coarsest spacing, two of the silent ones, the cost at 2000 nodes"
#: The estimate's cost at 10^5 nodes, at most this share of the solve's.
COST_TARGET = 0.5

CASES = [
    # (scene, method, order, spacings, extra options, label)
    ("bvp1d", "ssph", 2, (1 / 5, 1 / 20), {}, ""),
    ("bvp1d", "dtm3", 4, (1 / 5, 1 / 20), {}, ""),
    ("laplace2d", "dtm3", 2, (0.5, 0.25), {}, "discontinuous boundary data"),
    ("laplace2d", "ssph", 2, (0.5, 0.25), {}, "discontinuous boundary data"),
    ("poisson2d", "ssph", 2, (0.5, 0.25, 0.125), {}, ""),
    ("poisson2d", "dtm3", 2, (0.5, 0.25, 0.125), {}, ""),
    ("poisson2d", "dtm4", 4, (0.5, 0.25, 0.125), {}, ""),
    ("poisson2d", "dtm4", 8, (0.5, 0.25), {}, ""),
    ("poisson2d", "dtm1", 2, (0.5, 0.25), {}, "inconsistent method"),
    ("poisson2d", "dtm2", 2, (0.5, 0.25), {}, ""),
    ("poisson2d", "dtm3", 2, (0.25, 0.125), {"jitter": 0.2}, "jittered nodes"),
    ("poisson2d", "dtm4", 4, (0.25, 0.125), {"jitter": 0.2}, "jittered nodes"),
    ("poisson2d", "ssph", 2, (0.5, 0.25), {"rho": 4, "h_factor": 3}, "h factor 3"),
    ("poisson2d", "dtm3", 2, (0.5, 0.25), {"rho": 4, "h_factor": 5}, "h factor 5"),
    ("poisson2d", "dtm4", 2, (0.5, 0.25), {"rho": 4, "h_factor": 10}, "h factor 10"),
    ("poisson3d", "dtm4", 2, (0.25, 0.125), {}, ""),
    ("plate", "dtm4", 2, (1 / 15, 1 / 30), {}, "system"),
    ("plate", "ssph", 2, (1 / 15, 1 / 30), {}, "system"),
    ("kirsch", "dtm4", 2, (0.25, 0.125), {}, "curved part, system"),
    ("kirsch", "dtm4", 4, (0.25, 0.125), {}, "curved part, system"),
    ("beam", "dtm4", 4, (1 / 10, 1 / 20), {}, "fourth order"),
    ("beam", "ssph", 6, (1 / 10, 1 / 20), {}, "fourth order"),
    ("biharmonic2d", "dtm4", 4, (1 / 8, 1 / 16), {}, "fourth order"),
    ("diffusion2d", "dtm4", 2, (1 / 8, 1 / 16), {}, "variable coefficients"),
    ("diffusion2d", "ssph", 4, (1 / 8, 1 / 16), {}, "variable coefficients"),
    ("diffusion2d", "dtm3", 4, (1 / 8, 1 / 16), {"jitter": 0.2}, "variable coefficients, jittered"),
    ("diffusion3d", "dtm4", 2, (1 / 4, 1 / 8), {}, "variable coefficients"),
    ("graded_plate", "dtm4", 2, (1 / 8, 1 / 16), {}, "variable coefficients, system"),
    ("graded_plate", "dtm4", 4, (1 / 8, 1 / 16), {}, "variable coefficients, system"),
    ("bratu1d", "dtm3", 4, (1 / 10, 1 / 20), {}, "nonlinear (Newton)"),
    ("bratu1d", "ssph", 6, (1 / 10, 1 / 20), {}, "nonlinear (Newton)"),
    ("burgers1d", "dtm4", 4, (1 / 20, 1 / 40), {}, "nonlinear, layer"),
    ("nonlinear_heat2d", "dtm3", 4, (1 / 10, 1 / 20), {}, "nonlinear"),
    ("minimal_surface", "dtm4", 4, (1 / 10, 1 / 20), {}, "nonlinear, three factors"),
    ("minimal_surface", "ssph", 4, (1 / 10, 1 / 20), {}, "nonlinear, three factors"),
]
QUICK_CASES = {0, 5, 16}
SILENT = [
    (
        "poisson2d, ssph, h factor 3, spacing 0.5",
        "poisson2d",
        {"method": "ssph", "order": 2, "spacing": 0.5, "rho": 4, "h_factor": 3},
    ),
    (
        "poisson2d, ssph, h factor 3, spacing 0.125",
        "poisson2d",
        {"method": "ssph", "order": 2, "spacing": 0.125, "rho": 4, "h_factor": 3},
    ),
    (
        "poisson2d, dtm3, h factor 5, spacing 0.25",
        "poisson2d",
        {"method": "dtm3", "order": 2, "spacing": 0.25, "rho": 4, "h_factor": 5},
    ),
    (
        "poisson2d, dtm4, h factor 10, spacing 0.25",
        "poisson2d",
        {"method": "dtm4", "order": 2, "spacing": 0.25, "rho": 4, "h_factor": 10},
    ),
    (
        "poisson2d, dtm3, h factor 10, spacing 0.5",
        "poisson2d",
        {"method": "dtm3", "order": 2, "spacing": 0.5, "rho": 4, "h_factor": 10},
    ),
    (
        "poisson2d, every node a Dirichlet node (spacing 100)",
        "poisson2d",
        {"method": "dtm3", "order": 2, "spacing": 100},
    ),
    (
        "a mixed derivative (u_xx + u_xy + u_yy = f), dtm3 at order 2, spacing 0.125 (it converged to a wrong "
        "solution; with U(1,1) kept free it converges, docs/methods.md)",
        "mixed",
        {"method": "dtm3", "order": 2, "spacing": 0.125},
    ),
    ("the same with dtm1", "mixed", {"method": "dtm1", "order": 2, "spacing": 0.125}),
]
COST = [("poisson2d", "dtm4", 2), ("poisson2d", "dtm4", 4), ("poisson2d", "ssph", 2), ("diffusion2d", "dtm4", 2)]


def mixed_scene():
    """u_xx + u_xy + u_yy = f on [0, 2]^2, Dirichlet data from the exact solution."""
    import sympy as sp

    x, y = sp.symbols("x y")
    u = sp.Function("u")(x, y)
    exact = sp.sin(x) * sp.cos(y) + sp.exp(x * y / 4)
    lhs = u.diff(x, 2) + u.diff(x, y) + u.diff(y, 2)
    return dtmgen.Scene(
        name="mixed",
        coordinates=(x, y),
        fields=(u,),
        equations=(sp.Eq(lhs, lhs.subs(u, exact).doit()),),
        domain=dtmgen.Box([[0, 2], [0, 2]]),
        boundary=(dtmgen.dirichlet("all", u, exact),),
        exact={u: exact},
    )


def run_case(scene, method, order, spacing, options, support="nearest"):
    options = dict(options, estimate_support=support)
    jitter = options.pop("jitter", 0.0)
    nodes = jittered_grid(dtmgen.load_scene(scene), spacing, jitter, seed=0) if jitter else None
    where = {} if nodes is not None else {"spacing": spacing}  # a node set of its own goes beside the options
    return dtmgen.solve(scene, SolveOptions(method=method, order=order, **where, **options), nodes=nodes)


def run(report: Report) -> None:
    quick = report.quick
    rows, ratios = [], []
    for k, (scene, method, order, spacings, options, label) in enumerate(CASES):
        if quick and k not in QUICK_CASES:
            continue
        for spacing in spacings[:1] if quick else spacings:
            try:
                result = run_case(scene, method, order, spacing, options)
            except (LocalSystemError, SolveError, KernelError, NodeError, dtmgen.SceneError) as exc:
                rows.append(
                    f"| {scene} | {method} | {order} | {spacing:.4g} | refused: {str(exc).split(';')[0][:60]} |||||||"
                )
                continue
            true, estimate = result.l2_error_percent, result.extra["estimated_error_percent"]
            ratio = estimate / true if estimate is not None and true else None
            if ratio is not None:
                ratios.append((ratio, label))
            warned = "yes" if result.extra["warnings"] else ""
            note = ", ".join(filter(None, [label, "jitter 0.2" if options.get("jitter") else ""])).strip(", ")
            whole = run_case(scene, method, order, spacing, options, "default")  # the default supports'
            old = whole.extra["estimated_error_percent"]
            old_ratio = old / true if old is not None and true else None
            by_order = (result.extra.get("estimate") or {}).get("percent_by_order", {})
            orders = ", ".join(f"{k}: {_fmt(v)}" for k, v in sorted(by_order.items()))
            rows.append(
                f"| {scene} | {method} | {order} | {spacing:.4g} | {result.nodes.count} | {true:.3g} | "
                f"{_fmt(estimate)} | {_fmt(ratio, 2)} | {_fmt(old_ratio, 2)} | {orders} | {warned} | {note} |"
            )
            print(rows[-1], flush=True)
            timing = [(r.extra.get("estimate") or {}).get("seconds") for r in (result, whole)]
            print(f"    estimate seconds: nearest {timing[0]}, default {timing[1]}", flush=True)
            where = f"{scene} {method} p{order} h={spacing:.4g}" + (f" ({label})" if label else "")
            report.figure(f"{where}: effectivity", ratio, "", f"true {true:.3g} %, estimate {_fmt(estimate)} %")
    cost_rows = cost(report)
    inside = sum(0.5 <= r <= 2 for r, _ in ratios)
    lowest = min(ratios, default=(math.nan, ""))
    report.figure("solves with an effectivity", len(ratios), "")
    report.figure("effectivity between 0.5 and 2", inside, "", f"of {len(ratios)}")
    report.figure("lowest effectivity", lowest[0], "", lowest[1])
    text = [
        "# The error estimate: effectivity and cost",
        "",
        "Every result of `dtmgen solve` and `dtmgen.solve` carries `estimated_error_percent`: the Eq. 5.4 norm",
        "of the larger difference between the solve and DTM-IV solves of orders p + 1 and p + 2 on the same nodes,",
        'relative to that reference (dtmgen/drivers/estimate.py; docs/methods.md, "Error estimate"). Each',
        "reference fits each node on its nearest neighbours, two neighbour values per local unknown, within the",
        "default support of the reference's order (`--estimate-support nearest`, the default); `effectivity,",
        "default supports` is the same solve's estimate with those default supports whole (`--estimate-support",
        "default`), and `estimate % by reference order` the difference from each reference alone. The",
        "effectivity is the estimate over the true error against the scene's `[exact]`. `warned`: the result",
        "carries a warning (an estimate above 10 %, a method outside its consistency, an inconsistent fit, a",
        "corner where the boundary data jump, a solve that may have lost accuracy). Produced by",
        f"`.venv/bin/python benchmarks/run.py effectivity` (Python {platform.python_version()}, {platform.machine()},",
        "2 cores).",
        "",
        f"Of {len(ratios)} solves, {inside} have an effectivity between 0.5 and 2; the lowest is "
        f"{lowest[0]:.2f} ({lowest[1] or 'no label'}).",
        "",
        "| scene | method | order | spacing | nodes | true error % | estimate % | effectivity | "
        "effectivity, default supports | estimate % by reference order | warned | case |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
    ]
    text += ["## Results that used to pass silently", ""]
    text += [
        "Each solve below used to exit with status 0 and no warning. `dtmgen solve` now prints each warning on",
        "stderr and adds it to the JSON's `warnings`; `--strict` makes it an error (exit status 4).",
        "",
    ]
    for label, scene, options in SILENT[:2] if quick else SILENT:
        result = dtmgen.solve(mixed_scene() if scene == "mixed" else scene, SolveOptions(**options))
        shown = "; ".join(w[:160] for w in result.extra["warnings"]) or "(no warning)"
        text.append(
            f"* {label}: L2 error {_fmt(result.l2_error_percent)} %, estimate "
            f'{_fmt(result.extra.get("estimated_error_percent"))} %: "{shown}"'
        )
    text.append("")
    if cost_rows:
        text += [
            "## Cost at 10^5 nodes",
            "",
            "The estimate (its two reference discretisations and their global solves, which reuse the solve's",
            'supports and factors or AMG cycle: docs/methods.md, "Error estimate") against the solve it',
            "accompanies, in one process after a warm-up (modules and kernels cached), best of two; the last two",
            "columns are the same estimate with the references on the default supports whole",
            "(`--estimate-support default`); `dtmgen solve --no-estimate` (or `estimate=False`) skips it.",
            "",
            "| scene | method | order | solve (s) | estimate (s) | ratio | estimate, default supports (s) | ratio |",
            "|---|---|---|---|---|---|---|---|",
            *cost_rows,
            "",
        ]
    write_page(report.output_path("docs/estimates.md"), "\n".join(text))


def cost(report: Report) -> list[str]:
    rows = []
    nodes = 2000 if report.quick else 100_000
    for scene, method, order in COST[:1] if report.quick else COST:
        dtmgen.solve(scene, SolveOptions(method=method, order=order, nodes=2000))  # warm the caches
        best_solve = best_estimate = best_default = math.inf
        for _ in range(1 if report.quick else 2):
            tick = time.perf_counter()
            dtmgen.solve(scene, SolveOptions(method=method, order=order, estimate=False, nodes=nodes))
            best_solve = min(best_solve, time.perf_counter() - tick)
            # the estimate as dtmgen.solve makes it (reusing the solve's supports and global solver)
            result = dtmgen.solve(scene, SolveOptions(method=method, order=order, nodes=nodes))
            best_estimate = min(best_estimate, result.extra["estimate"]["seconds"])
            whole = SolveOptions(method=method, order=order, nodes=nodes, estimate_support="default")
            best_default = min(best_default, dtmgen.solve(scene, whole).extra["estimate"]["seconds"])
        ratio = best_estimate / best_solve
        rows.append(
            f"| {scene} | {method} | {order} | {best_solve:.2f} | {best_estimate:.2f} | {ratio:.2f} | "
            f"{best_default:.2f} | {best_default / best_solve:.2f} |"
        )
        print(rows[-1], flush=True)
        label = f"cost {scene} {method} p{order}, {result.nodes.count} nodes"
        report.figure(f"{label}: solve", best_solve, "s")
        report.figure(f"{label}: estimate", best_estimate, "s")
        report.figure(f"{label}: estimate / solve", ratio, "x")
        report.target(f"{label}: estimate / solve", "<=", COST_TARGET, "the estimate costs at most half the solve")
    return rows


def _fmt(value, digits=3) -> str:
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "-"
    return f"{value:.{digits}g}" if digits == 3 else f"{value:.2f}"
