"""The library front door of transient scenes: ``dtmgen.solve_transient`` (docs/transient.md)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from .drivers.transient import TransientError, TransientResult, integrate
from .options import SolveOptions
from .scene.time import TransientScene, load_transient_scene

__all__ = ["TransientError", "TransientResult", "solve_transient"]


def solve_transient(
    scene: TransientScene | str | Path,
    options: SolveOptions | None = None,
    *,
    dt: float | None = None,
    steps: int | None = None,
    integrator: str = "auto",
    time_order: int | None = None,
    snapshots: int = 0,
    **changes,
) -> TransientResult:
    """Step a transient scene (a file, a shipped name or a :class:`TransientScene`) from its start
    to its stop time. The space options are :class:`~dtmgen.options.SolveOptions` or its fields as
    keywords (``method``, ``order``, ``spacing``, ...), as for :func:`dtmgen.solve`; ``dt`` or
    ``steps`` sets the step, ``integrator`` is ``auto``, ``taylor``, ``cn`` or ``bdf2`` and
    ``time_order`` taylor's order (1-8). ``result.l2_error_percent`` is the error at the stop time,
    ``result.history`` its history, ``result.field(name)`` the final nodal values."""
    if not isinstance(scene, TransientScene):
        scene = load_transient_scene(scene)
    options = SolveOptions(**changes) if options is None else replace(options, **changes)
    return integrate(
        scene, options, dt=dt, steps=steps, integrator=integrator, time_order=time_order, snapshots=snapshots
    )
