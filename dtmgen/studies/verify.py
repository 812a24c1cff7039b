"""``dtmgen verify``: a refinement study per method and order against the scene's exact solution.

The observed rate between two levels is ``log2(e_D / e_D/2)``. A row is *flagged* (not
converging) when one of its rates is below :data:`MIN_RATE`, when its rate falls by more than
:data:`MAX_RATE_SPREAD` from one level to the next, or when its rates go up and down by more
than that (a rate that only climbs is the error reaching its asymptotic regime: DTM-IV on
diffusion2d at order 6 gives 7.7 then 9.2); a rate from an error at the rounding floor (below
:data:`ROUNDING_FLOOR` percent) says nothing about convergence and is left out of that test.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from ..codegen.cache import as_scene
from ..drivers.dispatch import solve_scene as solve
from ..runtime import METHODS, KernelError, LocalSystemError, NodeError, SolveError
from ..scene.errors import SceneError
from .sweep import OptionError, check_choices, check_positive

MIN_RATE = 0.5
MAX_RATE_SPREAD = 1.5
ROUNDING_FLOOR = 1e-8  # percent
NOT_CONVERGING = (
    f"a rate below {MIN_RATE}, falling by more than {MAX_RATE_SPREAD} between levels, or going up and down "
    f"by more than {MAX_RATE_SPREAD}: this method is not converging here"
)


def default_spacing(scene) -> float:
    """A quarter of the domain's shortest side."""
    return min(float(b - a) for a, b in scene.domain.bounds) / 4


def check_options(methods: Sequence[str], orders: Sequence[int], levels: int, spacing: float | None) -> None:
    """Refuse bad options before the first solve (:class:`~.sweep.OptionError`)."""
    check_choices("methods", methods, METHODS)
    check_positive("orders", orders, integer=True)
    if isinstance(levels, bool) or not isinstance(levels, int) or levels < 2:
        raise OptionError(f"levels: {levels!r} refused; a rate needs at least 2 levels")
    if spacing is not None:
        check_positive("spacing", [spacing])


def verify(
    scene_spec: str,
    methods,
    orders,
    levels: int = 3,
    spacing: float | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Errors on ``levels`` grids (the spacing halving from ``spacing``, by default a quarter of
    the shortest side) and the observed rates; every option is checked before the first solve."""
    methods, orders = tuple(methods), tuple(orders)
    check_options(methods, orders, levels, spacing)
    scene = as_scene(scene_spec)
    if len(scene.exact) != len(scene.fields):
        raise SceneError("verify needs an exact solution for every field ([exact] in the scene)", where=scene.origin)
    first = default_spacing(scene) if spacing is None else float(spacing)
    spacings = [first / 2**k for k in range(levels)]
    study = {"scene": scene.name, "spacings": spacings, "rows": []}
    total, done = len(methods) * len(orders) * levels, 0
    for method in methods:
        for order in orders:
            errors, reasons = [], []
            for d in spacings:
                try:
                    errors.append(solve(scene, method=method, order=order, spacing=d).l2_error_percent)
                    reasons.append("")
                except (LocalSystemError, SolveError, KernelError, NodeError, SceneError) as exc:
                    errors.append(None)
                    reasons.append(_reason(str(exc)))
                done += 1
                if progress is not None:
                    progress(f"[{done}/{total} solves] {method} order {order} spacing {d:.4g}")
            rates = [math.log2(a / b) if a and b else None for a, b in zip(errors, errors[1:], strict=False)]
            study["rows"].append(
                {
                    "method": method,
                    "order": order,
                    "errors": errors,
                    "rates": rates,
                    "reasons": reasons,
                    "flagged": flagged(errors, rates),
                    "refused": all(e is None for e in errors),
                }
            )
    return study


def flagged(errors: Sequence[float | None], rates: Sequence[float | None]) -> bool:
    """Whether a row's rates say the method is not converging (see the module docstring)."""
    usable = [
        r
        for r, coarse, fine in zip(rates, errors[:-1], errors[1:], strict=True)
        if r is not None and min(coarse, fine) >= ROUNDING_FLOOR
    ]
    if not usable:
        return False
    if min(usable) < MIN_RATE:
        return True
    steps = [b - a for a, b in zip(usable, usable[1:], strict=False)]
    falls = any(step < -MAX_RATE_SPREAD for step in steps)
    rising = all(step >= 0 for step in steps)  # a rate climbing to its asymptote is convergence
    return falls or (not rising and max(usable) - min(usable) > MAX_RATE_SPREAD)


def _reason(message: str) -> str:
    """A refusal's reason without its advice: the message up to its first ``;`` outside
    parentheses (``(limit 1e+12; it is rank-deficient)`` stays whole)."""
    depth = 0
    for i, ch in enumerate(message):
        depth += {"(": 1, ")": -1}.get(ch, 0)
        if ch == ";" and depth <= 0:
            return message[:i]
    return message


def format_study(study: dict) -> str:
    head = (
        f"{'method':<6} {'order':>5} | "
        + " | ".join(f"{f'spacing={d:.4g}':<14}" for d in study["spacings"])
        + " | ! | rates"
    )
    lines = [f"refinement study of {study['scene']} (L2 error %, observed rate log2(e_D / e_D/2))", head]
    for row in study["rows"]:
        errs = " | ".join(f"{e:<14.3g}" if e is not None else f"{'refused':<14}" for e in row["errors"])
        rates = ", ".join(f"{r:.2f}" if r is not None else "-" for r in row["rates"])
        mark = "!" if row["flagged"] else " "
        lines.append(f"{row['method']:<6} {row['order']:>5} | {errs} | {mark} | {rates}")
        for reason in dict.fromkeys(r for r in row["reasons"] if r):
            lines.append(f"{'':14}refused: {reason}")
    if any(row["flagged"] for row in study["rows"]):
        lines.append(f"!: {NOT_CONVERGING}")
    refused = [f"{row['method']} order {row['order']}" for row in study["rows"] if row["refused"]]
    if refused:
        lines.append(f"refused at every level: {', '.join(refused)}")
    return "\n".join(lines)
