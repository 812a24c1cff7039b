"""``dtmgen solve``: one solve of any scene (steady, nonlinear, transient) through the front door
:func:`dtmgen.solve`, its summary, and the outputs asked for (``--json``, ``--plot``, ``--vtk``)."""

from __future__ import annotations

import sys
from pathlib import Path

from ..options import SolveOptions, TimeOptions
from .arguments import EXIT_CODES, add_options, assignments, options_from, points, positive
from .progress import StepProgress

#: States kept for a transient scene's ``--vtk out.pvd`` and ``--plot`` (evenly spaced, the last always).
SNAPSHOTS = 50
#: The rows of the options table that ``solve`` takes, in the order ``--help`` lists them.
SOLVE_ROWS = (
    "method",
    "order",
    "terms",
    "spacing",
    "nodes",
    "kernel",
    "rho",
    "h_factor",
    "jitter",
    "local_solve",
    "precision",
    "solver",
    "share_patterns",
    "share_mirrors",
    "max_condition",
    "residual_tolerance",
    "family",
    "estimate",
    "estimate_support",
    "strict",
    "newton_tol",
    "max_newton",
    "initial",
    "fill",
    "seed",
)


def register(commands) -> None:
    sol = commands.add_parser("solve", help="solve a scene with one of the meshless methods", epilog=EXIT_CODES)
    sol.add_argument("scene", help="a scene file or the name of a shipped scene (steady, nonlinear or transient)")
    grid = sol.add_mutually_exclusive_group()  # one of them, unless the domain brings its nodes
    add_options(sol, SolveOptions, only=SOLVE_ROWS, required=("method",), group={"spacing": grid, "nodes": grid})
    sol.add_argument("--shape-d", type=positive, help="shape parameter d of the Table 6.1 CSRBFs (instead of --rho)")
    add_options(sol, TimeOptions, defaults={"integrator": None})  # None: not given (refused on a steady scene)
    sol.add_argument(
        "--at",
        type=points,
        metavar='"X,Y; X,Y"',
        help="print every field and derived quantity at these points (from the nearest node's local expansion); "
        "the JSON carries them as at",
    )
    sol.add_argument("--profile", action="store_true", help="print where the time goes (stages and hot functions)")
    sol.add_argument("--json", type=Path, help="write the result as JSON")
    sol.add_argument(
        "--plot", type=Path, help="PNG of the solution along the domain's mid line (transient: its history)"
    )
    sol.add_argument(
        "--vtk",
        type=Path,
        help="VTK (.vtu) file of nodes, fields, derived quantities and errors; a transient scene: a ParaView time "
        "series (.pvd, with one .vtu per kept time beside it)",
    )
    sol.set_defaults(run=run)


#: ``solve``'s time flags, for the refusal of a steady scene that is given one.
TIME_FLAGS = {"dt": "--dt", "steps": "--steps", "integrator": "--integrator", "time_order": "--time-order"}
TIME_FLAGS["tolerance"] = "--tolerance"
TIME_FLAGS["hyperviscosity"] = "--hyperviscosity"


def kernel_parameter(args) -> float | None:
    """The kernel's parameter: ``--rho`` or ``--shape-d``, whichever the kernel takes (the other is
    refused, naming it)."""
    from ..runtime.kernels import KERNELS
    from ..scene import SceneError

    spec = KERNELS.get(args.kernel)
    if spec is None:
        raise SceneError(f"unknown kernel {args.kernel!r}; choose one of {sorted(KERNELS)}")
    parameter = args.rho if spec.parameter == "rho" else args.shape_d
    other = args.shape_d if spec.parameter == "rho" else args.rho
    if other is not None:
        wrong, right = ("--shape-d", "--rho") if spec.parameter == "rho" else ("--rho", "--shape-d")
        raise SceneError(f"{wrong} does not apply to kernel {args.kernel!r} (it takes {right})")
    return parameter


def solve_options(args, scene) -> SolveOptions:
    """``solve``'s arguments as one :class:`~dtmgen.options.SolveOptions` (the table's rows, the
    kernel's parameter from ``--rho`` or ``--shape-d``, ``time`` for a transient scene)."""
    from ..api import is_transient

    given = [flag for dest, flag in TIME_FLAGS.items() if getattr(args, dest) is not None]
    time = None
    if is_transient(scene):
        snapshots = SNAPSHOTS if (args.vtk or args.plot) else 0
        time = options_from(args, TimeOptions, integrator=args.integrator or "auto", snapshots=snapshots)
    elif given:
        from ..scene import SceneError

        raise SceneError(f"{given[0]} applies to transient scenes (with a [time] table); {args.scene!r} is steady")
    if args.jitter and args.spacing is None:
        from ..scene import SceneError

        raise SceneError("--jitter needs --spacing")
    return options_from(
        args,
        SolveOptions,
        rho=kernel_parameter(args),
        initial=assignments(args.initial, scene.field_names, "--initial"),
        time=time,
    )


def run(args) -> int:
    from .. import api
    from ..codegen.compiled_scene import load_compiled
    from ..runtime import KernelError, LocalSystemError, NodeError, SolveError
    from ..scene import SceneError

    scene = load_compiled(args.scene)  # from the cache, without SymPy, where it holds the file
    transient = api.is_transient(scene)
    vtk = str(args.vtk or "").lower()
    if args.vtk is not None and transient != vtk.endswith(".pvd"):
        raise SceneError(
            f"--vtk {args.vtk}: a transient scene writes a ParaView time series: give a .pvd file"
            if transient
            else f"--vtk {args.vtk}: a .pvd time series is for transient scenes; a steady solve writes .vtu"
        )
    options = solve_options(args, scene)
    if args.at is not None:  # the points, checked against the scene before anything is solved
        if transient:
            raise SceneError("--at evaluates a steady result; a transient scene's values are in its --vtk series")
        from ..runtime.point_values import check_points

        check_points(scene, args.at)
    failures = (KernelError, LocalSystemError, NodeError, SolveError)
    if transient:
        from ..drivers.transient import TransientError

        failures = (*failures, TransientError)
    profiler = _profiler() if args.profile else None
    progress = StepProgress(scene.name, scene.time.stop, estimate=options.estimate) if transient else None
    try:
        try:
            result = api.solve(scene, options, on_step=progress) if transient else api.solve(scene, options)
        except api.ResultWarning as exc:  # --strict: reported after the summary, the outputs still written
            result = exc.result
    except failures as exc:
        print(f"dtmgen: error: {exc}", file=sys.stderr)
        if transient and getattr(exc, "result", None) is not None:
            _write_partial(args, exc.result)
        return 3
    finally:
        if progress is not None:
            progress.stop()
    if profiler is not None:
        profiler.disable()
    if transient:
        return _report_transient(args, result)
    return _report_steady(args, result, options, profiler)


# -- steady and nonlinear scenes ---------------------------------------------------------------
def _report_steady(args, result, options: SolveOptions, profiler) -> int:
    from ..runtime.kernels import KERNELS

    data = result.as_dict()
    data["warnings"] = list(result.extra.get("warnings", []))
    data["estimated_error_percent"] = result.extra.get("estimated_error_percent")
    data["estimate"] = result.extra.get("estimate")
    if not args.strict:
        for warning in data["warnings"]:
            print(f"warning: {warning}", file=sys.stderr)
    name = "rho" if KERNELS[args.kernel].parameter == "rho" else "shape d"
    print(
        f"{data['scene']}: {data['method']} order {data['order']} terms {data['terms'] or 'all'}, "
        f"{data['nodes']} nodes, kernel {data['kernel']} ({name} = {data['kernel_parameter']:g}, "
        f"h = {data['h_factor']:g} x spacing)"
    )
    print("  " + error_line(data, options))
    if result.extra.get("support_note"):
        print(f"  {result.extra['support_note']}")
    precision = ""
    if data.get("precision") == "extended":
        precision = f"; rows in extended precision, {data['refinement_steps']} refinement steps"
    print(f"  max local condition {data['max_local_condition']:.3g}, residual {data['residual']:.2e}{precision}")
    if data.get("solver_fallback"):
        print(f"  global solve: {data['solver_fallback']}")
    if "newton_iterations" in result.extra:
        residuals = ", ".join(f"{r:.1e}" for r in result.extra["newton_residuals"])
        print(f"  Newton: {result.extra['newton_iterations']} iterations, residuals [{residuals}]")
    timings = format_timings(data["timings"])
    if data["estimate"] is not None:
        timings += f"; error estimate {data['estimate']['seconds']:.3f} s"
    print("  timings: " + timings)
    if profiler is not None:
        _print_profile(data, profiler)
    if args.at is not None:
        data["at"] = result.at(args.at)
        for entry in data["at"]:
            values = ", ".join(f"{k} = {v:.10g}" for k, v in entry["values"].items())
            print(f"  at {tuple(entry['point'])}: {values}")
    _write_steady_outputs(args, result, data)
    return _strict_exit(args, data["warnings"])


def error_line(data: dict, options: SolveOptions) -> str:
    """The L2 error against the exact solution and the estimated error, each where there is one;
    without an estimate, why not."""
    err, estimated = data["l2_error_percent"], data["estimated_error_percent"]
    if estimated is not None:
        if err is None:
            return f"estimated error {estimated:.3g} %"
        return f"L2 error {err:.6g} % (estimated {estimated:.3g} %)"
    why = "--no-estimate" if not options.estimate else (data["estimate"] or {}).get("reason") or "no reference solve"
    return f"L2 error {err:.6g} % (no error estimate: {why})" if err is not None else f"no error estimate: {why}"


def _write_steady_outputs(args, result, data: dict) -> None:
    """``--json``, ``--plot`` and ``--vtk`` (the per-node estimate as ``<field>_estimate``)."""
    import json

    if args.json:
        from ..outputs.atomic import write_atomic

        write_atomic(args.json, json.dumps(data, indent=2) + "\n")
    if args.plot:
        from ..outputs.plots import profile_plot

        profile_plot(result, args.plot)
    if args.vtk:
        from ..outputs.vtk import write_vtk

        print(f"  wrote {write_vtk(result, args.vtk)}")


def _strict_exit(args, warnings: list[str]) -> int:
    if args.strict and warnings:
        for warning in warnings:
            print(f"dtmgen: error (--strict): {warning}", file=sys.stderr)
        return 4
    return 0


#: The parts of the local work; their subtotal is the timing "assemble".
LOCAL_WORK = ("kernel", "local_solve", "assembly")


def format_timings(timings: dict) -> str:
    """The solve's timings in order, with the local work (``assemble``) shown as the subtotal of
    its parts: ``local work 0.012 s (kernel 0.003, local_solve 0.004, assembly 0.005)``."""
    parts = []
    for key, value in timings.items():
        if key == "assemble":
            continue
        if key in LOCAL_WORK:
            if key == next(k for k in timings if k in LOCAL_WORK):
                subtotal = timings.get("assemble", sum(timings.get(k, 0.0) for k in LOCAL_WORK))
                inner = ", ".join(f"{k} {timings[k]:.3f}" for k in LOCAL_WORK if k in timings)
                parts.append(f"local work {subtotal:.3f} s ({inner})")
            continue
        parts.append(f"{key} {value:.3f} s")
    return ", ".join(parts)


def _profiler():
    import cProfile

    profiler = cProfile.Profile()
    profiler.enable()
    return profiler


def _print_profile(data: dict, profiler) -> None:
    import io
    import pstats

    t = data["timings"]
    total = t["total"]
    print("  where the time goes:")
    for stage in ("scene", "generate", "neighbours", "kernel", "local_solve", "assembly", "solve"):
        print(f"    {stage:<12} {t.get(stage, 0.0):9.3f} s  {100 * t.get(stage, 0.0) / total:5.1f} %")
    if data.get("solver"):
        print(f"    global solver: {data['solver']}, iterations: {data.get('iterations')}")
    if data.get("estimate"):
        print(f"    error estimate {data['estimate']['seconds']:9.3f} s  (beside the solve; --no-estimate skips it)")
    stream = io.StringIO()
    pstats.Stats(profiler, stream=stream).sort_stats("cumulative").print_stats(15)
    print("  hot functions (cumulative):")
    print("\n".join("    " + line for line in stream.getvalue().splitlines()[4:24] if line.strip()))


# -- transient scenes --------------------------------------------------------------------------
def _report_transient(args, result) -> int:
    import json

    data = result.as_dict()
    data["warnings"] = list(result.extra.get("warnings", []))
    data["estimated_error_percent"] = result.extra.get("estimated_error_percent")
    data["estimate"] = result.extra.get("estimate")
    if not args.strict:
        for warning in data["warnings"]:
            print(f"warning: {warning}", file=sys.stderr)
    print(
        f"{data['scene']}: {data['method']} order {data['order']}, {data['nodes']} nodes, kernel {data['kernel']}; "
        f"t = {data['start']:g} .. {data['stop']:g}"
    )
    print(f"  {result.extra['integrator_choice']}")
    for note in result.extra.get("notes", []):
        print(f"  note: {note}")
    adaptive = data.get("adaptive")
    if adaptive is None:
        print(f"  {data['integrator']} of order {data['time_order']}: {data['steps']} steps of dt = {data['dt']:.6g}")
    else:
        print(
            f"  {data['integrator']} of order {data['time_order']}: {adaptive['accepted']} steps "
            f"(dt {adaptive['dt_min']:.4g} .. {adaptive['dt_max']:.4g}), {adaptive['rejected']} rejected"
            + (f", {adaptive['runs']} runs" if adaptive["runs"] > 1 else "")
            + (
                f"; time estimate {adaptive['time_estimate_percent']:.3g} % "
                f"(tolerance {100 * adaptive['tolerance']:.3g} %)"
                if adaptive["time_estimate_percent"] is not None
                else ""
            )
        )
    stability = data.get("stability")
    if stability is not None:
        print(
            f"  explicit limit dt <= {stability['limit_dt']:.4g} (taylor order {stability['time_order']}, "
            f"spectral radius {stability['spectral_radius']:.4g})"
        )
    print("  " + transient_error_line(data, args.estimate))
    if data.get("energy_drift") is not None:
        print(f"  largest relative energy change {data['energy_drift']:.3g}")
    print("  timings: " + ", ".join(f"{k} {v:.3g} s" for k, v in data["timings"].items()))
    if args.json:
        from ..outputs.atomic import write_atomic

        write_atomic(args.json, json.dumps(data, indent=2) + "\n")
    if args.vtk:
        from ..outputs.time_series import write_time_series

        print(f"  wrote {write_time_series(result, args.vtk)} ({len(result.snapshots)} times)")
    if args.plot:
        from ..outputs.time_series import history_plot

        print(f"  wrote {history_plot(result, args.plot)}")
    return _strict_exit(args, data["warnings"])


def _write_partial(args, result) -> None:
    """A time integration stopped by an error: its JSON record (with ``failed``) and the time series
    up to the last accepted step, where asked for."""
    import json

    stopped = result.extra.get("stopped_at")
    if args.json:
        from ..outputs.atomic import write_atomic

        data = result.as_dict()
        write_atomic(args.json, json.dumps(data, indent=2) + "\n")
        print(f"  wrote {args.json} (the run up to t = {stopped:g})", file=sys.stderr)
    if args.vtk and result.snapshots:
        from ..outputs.time_series import write_time_series

        path = write_time_series(result, args.vtk)
        print(f"  wrote {path} ({len(result.snapshots)} times, up to t = {stopped:g})", file=sys.stderr)


def transient_error_line(data: dict, estimated: bool) -> str:
    """The error at the stop time against ``[exact]`` beside the estimate (its space and time parts),
    each where there is one; without an estimate, why not."""
    stop, err = data["stop"], data["l2_error_percent"]
    record = data.get("estimate")
    percent = data.get("estimated_error_percent")
    parts = []
    if record is not None:
        if record["space_percent"] is not None:
            parts.append(f"space {record['space_percent']:.3g} % against {record['method']} order {record['order']}")
        if record["time_percent"] is not None:
            parts.append(f"time {record['time_percent']:.3g} % by step halving")
    if percent is not None:
        if err is None:
            return f"estimated error at t = {stop:g}: {percent:.3g} % ({', '.join(parts)})"
        return f"L2 error at t = {stop:g}: {err:.6g} % (estimated {percent:.3g} %: {', '.join(parts)})"
    if not estimated:
        why = "--no-estimate"
    else:
        why = (record or {}).get("reason") or "no run to compare with"
        if parts:
            why += "; made: " + ", ".join(parts)
    if err is None:
        return f"no error estimate at t = {stop:g}: {why}"
    return f"L2 error at t = {stop:g}: {err:.6g} % (no error estimate: {why})"
