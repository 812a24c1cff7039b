"""The library front door: scene -> transform -> expansion -> generated module, and the solve.

:func:`solve` is the runtime's solve plus what a user's result carries: an a-posteriori error
estimate (:mod:`dtmgen.drivers.estimate`) and the warnings that tell a doubtful result from a good
one, which ``strict`` turns into an error.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from .codegen.cache import as_scene, cached_module, generate, local_expansion, write_module
from .codegen.compiled_scene import CompiledScene, load_compiled
from .drivers.dispatch import solve_scene
from .drivers.estimate import LARGE_ERROR_PERCENT, corner_jumps, estimate_error, exact_disagreement
from .options import AdaptOptions, OptionError, SolveOptions
from .runtime.result import SolveResult

if TYPE_CHECKING:
    from .drivers.adapt import AdaptResult
    from .drivers.continuation import continue_branch
    from .drivers.newton import NewtonError
    from .drivers.transient import TransientResult
    from .scene.time import TransientScene

#: Names that load on first use (PEP 562): a cached solve imports nothing symbolic.
_LAZY = {"continue_branch": ".drivers.continuation", "NewtonError": ".drivers.newton"}


def __getattr__(name: str):
    if name in _LAZY:
        from importlib import import_module

        value = getattr(import_module(_LAZY[name], __package__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'dtmgen.api' has no attribute {name!r}")


if TYPE_CHECKING:
    from .runtime.nodes import NodeSet

__all__ = [
    "NewtonError",
    "eigen",
    "adapt",
    "continue_branch",
    "ResultWarning",
    "as_scene",
    "cached_module",
    "generate",
    "local_expansion",
    "solve",
    "write_module",
]


class ResultWarning(RuntimeError):
    """A result with warnings, refused because ``strict`` was asked for; ``result`` is attached."""

    def __init__(self, message: str, result: SolveResult):
        super().__init__(message)
        self.result = result


def solve(
    scene, options: SolveOptions | None = None, *, nodes: NodeSet | None = None, on_step=None
) -> SolveResult | TransientResult:
    """Solve any scene: a file, a shipped scene's name, a :class:`~dtmgen.Scene` or a transient
    scene, by ``options`` (a :class:`~dtmgen.options.SolveOptions`, the command line's table:
    ``method``, ``order``, ``spacing``, ``rho``, ``h_factor``, ...; the defaults where None);
    ``nodes``, a :class:`~dtmgen.runtime.nodes.NodeSet` of your own in place of generated ones.

    A steady scene's result carries the error estimate in ``result.extra["estimated_error_percent"]``
    (unless ``estimate=False``) and every warning in ``result.extra["warnings"]``; ``strict=True``
    raises :class:`ResultWarning` when there is one. A nonlinear scene is solved by Newton's method
    (``initial``, ``newton_tol``, ``max_newton``; a :class:`NewtonError` when it does not converge).
    A transient scene (a ``[time]`` table) is stepped from its start to its stop time by
    ``options.time`` (:class:`~dtmgen.options.TimeOptions`; ``on_step(step, total, t)`` is told of
    each step) and gives a :class:`~dtmgen.drivers.transient.TransientResult`; time options on a
    steady scene are refused. A file or name whose scene the cache holds compiled is read from
    there, without SymPy (dtmgen/codegen/compiled_scene.py: ``result.scene`` is then a compiled
    scene, which answers as the scene does)."""
    scene = load_compiled(scene) if isinstance(scene, str | Path) else scene  # no SymPy where the cache holds it
    options = SolveOptions() if options is None else options
    if not isinstance(options, SolveOptions):
        raise OptionError(
            "options must be a SolveOptions (dtmgen.SolveOptions(method=..., spacing=...)), not "
            f"{type(options).__name__}"
        )
    if is_transient(scene):
        if nodes is not None:
            raise OptionError("a transient scene's space operator takes its nodes from options (spacing or nodes)")
        return _step(scene, options, on_step)
    if options.time is not None:
        raise OptionError(f"time options apply to transient scenes (with a [time] table); {scene.name!r} is steady")
    # fields in products or inside functions: Newton's method (drivers/newton.py)
    result = solve_scene(scene, options, nodes=nodes, keep_solver=options.estimate)
    options = SolveOptions(**result.extra["options"])
    warnings = result.extra["warnings"]
    reuse = result.extra.pop("_reuse", None)  # the solve's preconditioner and supports, for the estimate only
    if options.estimate:
        estimate = estimate_error(
            result, replace(options, estimate=False, strict=False), reuse, support=options.estimate_support
        )
        result.extra["estimated_error_percent"] = estimate.percent
        result.extra["estimate"] = estimate.as_dict()
        result.extra["_estimate_nodes"] = estimate.nodes
        if estimate.percent is None:
            warnings.append(f"no error estimate: {estimate.reason}")
        elif estimate.percent > LARGE_ERROR_PERCENT:
            warnings.append(
                f"the estimated error is {estimate.percent:.3g} % (against a solve of order {estimate.order}): "
                "refine the nodes, raise the order, or check the support (rho, h factor)"
            )
        disagreement = exact_disagreement(result, estimate.percent)  # a wrong [exact], or another branch
        if disagreement:
            warnings.append(disagreement)
    warnings.extend(corner_jumps(result))
    if options.strict and warnings:
        raise ResultWarning("strict: the result has warnings: " + " | ".join(warnings), result)
    return result


def _load_scene(spec: str | Path):
    """A scene file or shipped name, loaded (the reader imports SymPy; :func:`solve` reads a cached
    scene's compiled module instead, dtmgen/codegen/compiled_scene.py)."""
    from .scene.loader import load_scene

    return load_scene(spec)


def is_transient(scene) -> bool:
    """Whether a loaded scene is transient (a compiled scene never is: nothing symbolic is imported for it)."""
    if isinstance(scene, CompiledScene):
        return False
    from .scene.time import TransientScene

    return isinstance(scene, TransientScene)


def _step(scene: TransientScene, options: SolveOptions, on_step) -> TransientResult:
    """A transient scene stepped in time (drivers/transient/) by ``options.time``."""
    from .drivers.transient import integrate

    result = integrate(scene, options, on_step=on_step)
    warnings = result.extra.setdefault("warnings", [])
    if options.strict and warnings:
        raise ResultWarning("strict: the result has warnings: " + " | ".join(warnings), result)
    return result


def eigen(scene, options: SolveOptions | None = None, *, nodes: NodeSet | None = None):
    """The eigenvalues of a scene that names one (``eigenvalue = "lam"``): ``options.eigen``'s
    ``count`` of them nearest its ``near`` (default: the lowest; :class:`~dtmgen.options.EigenOptions`),
    each with its multiplicity, estimated error and mode shape, the spurious ones discarded and listed
    (docs/eigen.md): an :class:`~dtmgen.drivers.eigen.EigenResult`. Options as :func:`solve`
    (``method`` ssph, dtm3 or dtm4, default dtm4; ``order``, ``spacing`` or ``nodes``, ``estimate``)."""
    from .drivers.eigen import solve_eigen

    return solve_eigen(scene, options, nodes=nodes)


def adapt(
    scene,
    options: SolveOptions | None = None,
    adapt_options: AdaptOptions | None = None,
    *,
    out: str | Path | None = None,
    progress=None,
    on_iteration=None,
) -> AdaptResult:
    """Refine a steady scene's nodes where its estimated error is until the estimate, in the L2
    norm over the domain, is at or below the target (docs/adaptivity.md).

    ``options`` (a :class:`~dtmgen.options.SolveOptions`: ``method``, ``order``, ``spacing`` of the
    first node set, ``solver``, ...) solve each iteration; ``adapt_options`` (an
    :class:`~dtmgen.options.AdaptOptions`: ``target`` in percent, ``max_nodes``, ``max_iterations``,
    ``theta``, ``coarsen``, ``uniform``) drive the refinement. With ``out`` (a folder) every iteration is
    written there as it ends (:mod:`dtmgen.outputs.adapt`); ``progress(text)`` gets a line
    per iteration, ``on_iteration(record, result, is_best)`` each iteration's record and result.
    Returns an :class:`~dtmgen.drivers.adapt.AdaptResult`: ``reached`` says whether the target was,
    ``best`` is the result of least estimated error, ``history`` the iterations and ``uniform`` the
    uniform grids' line (unless ``uniform=False``)."""
    from .drivers.adapt import adapt as adapt_loop
    from .drivers.adapt import uniform_line
    from .drivers.adapt.loop import FIRST_DIVISIONS

    if not isinstance(adapt_options, AdaptOptions):
        raise OptionError(
            "adapt needs its target: dtmgen.adapt(scene, options, AdaptOptions(target=...)) (percent, the L2 norm)"
        )
    scene = _load_scene(scene) if isinstance(scene, str | Path) else scene
    if is_transient(scene):
        from .drivers.adapt import AdaptError

        raise AdaptError(
            f"scene {scene.name!r} is transient: adapt refines the nodes of a steady scene (the space operator of a "
            "transient scene takes one spacing while it steps); solve it on uniform grids (dtmgen solve --spacing "
            "--dt), or adapt its steady counterpart",
        )
    writer = None
    if out is not None:
        from .outputs.adapt import AdaptWriter

        writer = AdaptWriter(out, adapt_options.target)

    def told(record, result, is_best) -> None:
        if writer is not None:
            writer(record, result, is_best)
        if on_iteration is not None:
            on_iteration(record, result, is_best)

    run = adapt_loop(scene, options, adapt_options, on_iteration=told, progress=progress)
    if adapt_options.uniform:
        largest = max(h.nodes for h in run.history)
        first = run.options.spacing if isinstance(run.options.spacing, int | float) else None
        run.uniform = uniform_line(
            scene,
            run.options,
            min(adapt_options.max_nodes, 2 * largest),
            first=first or scene.domain.scale / FIRST_DIVISIONS,
            progress=progress,
        )
    if writer is not None:
        writer.finish(run)
    return run
