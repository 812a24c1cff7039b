"""``dtmgen verify``: a refinement study per method and order against the scene's exact solution."""

from __future__ import annotations

import math

from ..api import as_scene
from ..runtime import KernelError, LocalSystemError, NodeError, SolveError, solve
from ..scene.errors import SceneError


def verify(scene_spec: str, methods, orders, levels: int = 3) -> dict:
    """Errors on ``levels`` grids (spacing halving from a quarter of the shortest side) and rates."""
    scene = as_scene(scene_spec)
    if len(scene.exact) != len(scene.fields):
        raise SceneError("verify needs an exact solution for every field ([exact] in the scene)", where=scene.origin)
    shortest = min(float(b - a) for a, b in scene.domain.bounds)
    spacings = [shortest / (4 * 2**k) for k in range(levels)]
    study = {"scene": scene.name, "spacings": spacings, "rows": []}
    for method in methods:
        for order in orders:
            errors, reasons = [], []
            for spacing in spacings:
                try:
                    errors.append(solve(scene, method=method, order=order, spacing=spacing).l2_error_percent)
                    reasons.append("")
                except (LocalSystemError, SolveError, KernelError, NodeError, SceneError) as exc:
                    errors.append(None)
                    reasons.append(str(exc).split(";")[0])
            rates = [math.log2(a / b) if a and b else None for a, b in zip(errors, errors[1:], strict=False)]
            study["rows"].append(
                {"method": method, "order": order, "errors": errors, "rates": rates, "reasons": reasons}
            )
    return study


def format_study(study: dict) -> str:
    head = f"{'method':<6} {'order':>5} | " + " | ".join(f"h={h:<8.4g}" for h in study["spacings"]) + " | rates"
    lines = [f"refinement study of {study['scene']} (L2 error %, observed rate log2(e_h / e_h/2))", head]
    for row in study["rows"]:
        errs = " | ".join(f"{e:<10.3g}" if e is not None else f"{'refused':<10}" for e in row["errors"])
        rates = ", ".join(f"{r:.2f}" if r is not None else "-" for r in row["rates"])
        lines.append(f"{row['method']:<6} {row['order']:>5} | {errs} | {rates}")
        for reason in dict.fromkeys(r for r in row["reasons"] if r):
            lines.append(f"{'':14}refused: {reason}")
    return "\n".join(lines)
