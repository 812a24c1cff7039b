"""``dtmgen trade``: measure the speed-accuracy trade over a grid of configurations."""

from __future__ import annotations

import csv
import itertools
import json
from pathlib import Path

from ..codegen import write_atomic
from ..codegen.cache import as_scene
from .sweep import Config, check_axes, check_positive, local_client, pareto_front, recommend, run_sweep, run_time

DEFAULTS = {
    "methods": ("ssph", "dtm3", "dtm4"),
    "orders": (2, 4, 6, 8),
    "kernels": ("rsgf",),
    "parameters": (4.0, 5.0),
    "h_factors": (1.0, 1.5, 2.0),
}
CSV_COLUMNS = (
    "key",
    "status",
    "method",
    "order",
    "terms",
    "kernel",
    "parameter",
    "h_factor",
    "spacing",
    "nodes",
    "l2_error_percent",
    "max_local_condition",
    "residual",
    "total_s",
    "assemble_s",
    "solve_s",
    "peak_memory_mb",
    "reason",
)


def default_spacings(scene_spec: str) -> tuple[float, ...]:
    """A quarter, an eighth and a sixteenth of the domain's shortest side (1, 0.5, 0.25 on poisson2d)."""
    scene = as_scene(scene_spec)
    shortest = min(float(b - a) for a, b in scene.domain.bounds)
    return tuple(shortest / d for d in (4, 8, 16))


def grid(scene: str, methods, orders, spacings, kernels, parameters, h_factors, terms=(None,)) -> list[Config]:
    return [
        Config(scene=scene, method=m, order=o, terms=t, spacing=s, kernel=k, parameter=p, h_factor=h)
        for m, o, t, s, k, p, h in itertools.product(methods, orders, terms, spacings, kernels, parameters, h_factors)
    ]


def write_outputs(records: list[dict], out: Path, target: float | None) -> dict | None:
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for r in records:
        c = r["config"]
        t = r.get("timings", {})
        rows.append(
            {
                "key": r["key"],
                "status": r["status"],
                "method": c["method"],
                "order": c["order"],
                "terms": c["terms"],
                "kernel": c["kernel"],
                "parameter": c["parameter"],
                "h_factor": c["h_factor"],
                "spacing": c["spacing"],
                "nodes": r.get("nodes", c["nodes"]),
                "l2_error_percent": r.get("l2_error_percent"),
                "max_local_condition": r.get("max_local_condition"),
                "residual": r.get("residual"),
                "total_s": t.get("total"),
                "assemble_s": t.get("assemble"),
                "solve_s": t.get("solve"),
                "peak_memory_mb": r.get("peak_memory_mb"),
                "reason": r.get("reason", "")[:300],
            }
        )
    tmp = out / ".runs.csv.tmp"
    with tmp.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=CSV_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(out / "runs.csv")
    write_atomic(out / "runs.json", json.dumps(records, indent=1, default=str) + "\n")
    pareto_plot(records, out / "pareto.png")  # not drawn when no run has an error to plot
    if target is None:
        return None
    best = recommend(records, target)
    if best is not None:
        recommendation = {k: v for k, v in best.items() if k not in ("config",)}
        recommendation["target_percent"] = target
        recommendation["time_s"] = run_time(best)
        recommendation["command"] = "dtmgen solve " + best["config"]["scene"] + " " + " ".join(best["options"])
        write_atomic(out / "recommendation.json", json.dumps(recommendation, indent=2, default=str) + "\n")
        return recommendation
    return None


def plotted(records: list[dict]) -> list[dict]:
    """The runs the Pareto plot draws: solved, with a positive error (an exact solution)."""
    return [r for r in records if r["status"] == "solved" and r.get("l2_error_percent")]


def pareto_plot(records: list[dict], path: Path) -> Path | None:
    """The error-time plane of the solved runs with their Pareto front; ``None`` (nothing
    written) when no run has an error to plot."""
    solved = plotted(records)
    if not solved:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    for method in sorted({r["method"] for r in solved}):
        pts = [(run_time(r), r["l2_error_percent"]) for r in solved if r["method"] == method]
        ax.scatter(*zip(*pts, strict=True), s=14, alpha=0.7, label=method)
    front = pareto_front(records)
    if front:
        ax.step(
            [run_time(r) for r in front],
            [r["l2_error_percent"] for r in front],
            "k-",
            where="post",
            lw=1.5,
            label="Pareto front",
        )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("time per solve (s, code generation excluded)")
    ax.set_ylabel("L2 error (%)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def format_front(records: list[dict]) -> str:
    lines = [f"{'method':<6} {'order':>5} {'nodes':>6} {'kernel':<8} {'param':>5} {'h':>4} {'L2 %':>10} {'time s':>8}"]
    for r in pareto_front(records):
        c = r["config"]
        lines.append(
            f"{c['method']:<6} {c['order']:>5} {r['nodes']:>6} {c['kernel']:<8} {c['parameter'] or '-':>5} "
            f"{c['h_factor']:>4g} {r['l2_error_percent']:>10.3g} {run_time(r):>8.3f}"
        )
    return "\n".join(lines)


def trade(
    scene: str,
    out: Path | None,
    target: float | None,
    scheduler: str | None,
    workers: int | None,
    resume: bool,
    progress: bool = True,
    **axes,
) -> tuple[list[dict], dict | None]:
    """Sweep the grid of ``axes`` (each defaulting to :data:`DEFAULTS`); every axis, the target and
    the worker count are checked before the cluster starts (:class:`~.sweep.OptionError`)."""
    as_scene(scene)  # a bad scene is refused before anything runs
    spacings = axes.pop("spacings", None) or default_spacings(scene)
    unknown = set(axes) - set(DEFAULTS)
    if unknown:
        raise TypeError(f"unknown sweep axes {sorted(unknown)}; the axes are {['spacings', *DEFAULTS]}")
    options = {k: (axes.get(k) or v) for k, v in DEFAULTS.items()}
    check_axes(spacings=spacings, **options)
    if target is not None:
        check_positive("target", [target])
    if workers is not None:
        check_positive("workers", [workers], integer=True)
    configs = grid(scene, spacings=spacings, **options)
    if scheduler:
        from distributed import Client

        client = Client(scheduler)
    else:
        client = local_client(workers)
    try:
        records = run_sweep(configs, client, out=out, resume=resume, progress=progress)
    finally:
        cluster = getattr(client, "cluster", None)
        client.close()
        if cluster is not None and not scheduler:
            cluster.close()
    recommendation = (
        write_outputs(records, out, target)
        if out is not None
        else (recommend(records, target) if target is not None else None)
    )
    return records, recommendation
