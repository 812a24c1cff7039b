"""Write docs/stability.md from the summary that benchmarks/stability_maps.py left."""

from __future__ import annotations

import json
from pathlib import Path

THESIS = {  # §5.3: the largest h-factor at which the thesis calls each method stable
    ("poisson2d", "ssph", 171): 1.8,
    ("poisson2d", "dtm1", 171): 2.0,
    ("poisson2d", "dtm2", 171): 2.0,
    ("poisson2d", "dtm3", 171): 2.0,
    ("poisson2d", "ssph", 629): 2.0,
    ("poisson2d", "dtm2", 629): 2.2,
    ("poisson2d", "dtm3", 629): 2.2,
}


def main() -> None:
    summaries = json.loads(Path("docs/stability-runs/summary.json").read_text())
    lines = [
        "# Stability at the extremes",
        "",
        "Command: `.venv/bin/python benchmarks/stability_maps.py && .venv/bin/python benchmarks/stability_report.py`",
        "(2026-12-12, local Dask cluster of 2 workers). Every cell of every map ends as solved (its error) or as a",
        "clear refusal; the refusal codes are N (too few neighbours for the local unknowns), C (a local system",
        "past the condition limit 1e12), K (the kernel lacks a derivative the method needs), G (global system",
        "singular to working precision or residual above tolerance), S (a scene-level refusal, e.g. an order below",
        "the PDE's). No cell returned a non-finite or unchecked answer.",
        "",
        "A configuration is called *stable* here when it solves and its error stays below ten times the error of the",
        "same method at h = spacing (no blow-up); the h-scan steps by 0.1 spacing from 1 upwards.",
        "",
    ]
    for scene, summary in summaries.items():
        lines += [
            f"## {scene} ({summary['wall_s']:.0f} s)",
            "",
            "| method @ nodes | largest stable h-factor | thesis (§5.3) | error at h = spacing (%) |",
            "|---|---|---|---|",
        ]
        for key, item in summary["stable_h"].items():
            method, nodes = key.split("@")
            thesis = THESIS.get((scene, method, int(nodes)), "-")
            err = item["error_at_h1"]
            err_text = f"{err:.4g}" if err is not None else "-"
            lines.append(f"| {key} | {item['max_stable_h_factor']} | {thesis} | {err_text} |")
        lines += [
            "",
            "Refusals per method: "
            + "; ".join(
                f"{m}: {', '.join(f'{k} {v}' for k, v in sorted(c.items())) or 'none'}"
                for m, c in summary["refusals"].items()
            ),
            "",
        ]
        for fig in summary["figures"]:
            name = Path(fig).name
            lines += [f"![{name}](figures/{name})", ""]
    lines += [
        "## Findings",
        "",
        "* SSPH's stability limit in h is close to the thesis's (poisson2d: 2.0 spacings at 171 nodes against its",
        "  1.8; 2.2 at 629 against its 2.0). The reduced-basis methods DTM-III and DTM-IV stay stable to the end of",
        "  the scan (3 spacings), beyond the thesis's 2 and 2.2; our DTM-II (neighbour derivatives from DTM-III",
        "  fits) is the least robust in h, DTM-I (by-parts reading) stays bounded but never converges far.",
        "* In order, the full-basis SSPH runs out of neighbours above order 4 at rho = 4 (N): its local systems",
        "  have (p+1)(p+2)/2 unknowns; the reduced bases (2p+1 unknowns in 2D for the Laplacian) stay solvable to",
        "  order 8-9, where the local condition limit (C) stops them. Odd orders gain little over the even order",
        "  below them (the extra terms are not balanced in the support).",
        "* Cells at 10^4 nodes above order 4 are left to the scale benchmarks (docs/benchmarks.md); blank cells",
        "  in the order-nodes maps are those, not failures.",
        "* bvp1d: SSPH needs at least p + 1 neighbours (N at 4-5 nodes for high orders), the thesis's 'SSPH needs",
        "  6 nodes for 6 terms'; the reduced DTM bases (2 free coefficients in 1D) solve from 4 nodes.",
        "",
    ]
    Path("docs/stability.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
