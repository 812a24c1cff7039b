"""``dtmgen solve`` of a transient scene (a ``[time]`` table): the command line's time stepping,
its printout, JSON record, ParaView time series and plot (docs/transient.md)."""

from __future__ import annotations

import json
import sys

from .scene import SceneError

#: Options that only a transient scene takes (argparse destination -> option).
TIME_OPTIONS = {
    "dt": "--dt",
    "steps": "--steps",
    "integrator": "--integrator",
    "time_order": "--time-order",
    "tolerance": "--tolerance",
}
#: States kept for ``--vtk out.pvd`` and ``--plot`` (evenly spaced, the last always).
SNAPSHOTS = 50


def refuse_time_options(args) -> None:
    """A steady scene with a time option, or a ``.pvd`` output, is refused naming the option."""
    given = [option for dest, option in TIME_OPTIONS.items() if getattr(args, dest, None) is not None]
    if given:
        from .scene import load_scene

        load_scene(args.scene)  # a scene that does not parse (diff(u, t) without [time]) says so first
        raise SceneError(f"{given[0]} applies to transient scenes (with a [time] table); {args.scene!r} is steady")
    vtk = getattr(args, "vtk", None)
    if vtk is not None and str(vtk).lower().endswith(".pvd"):
        raise SceneError(f"--vtk {vtk}: a .pvd time series is for transient scenes; a steady solve writes .vtu")


def solve_transient(args, parameter) -> int:
    """Integrate the scene named by ``args.scene`` (exit status 0, 2 refused, 3 failed)."""
    from .drivers.transient import TransientError, integrate
    from .options import SolveOptions
    from .runtime import KernelError, LocalSystemError, NodeError, SolveError
    from .scene.time import load_transient_scene

    scene = load_transient_scene(args.scene)
    if args.vtk is not None and not str(args.vtk).lower().endswith(".pvd"):
        raise SceneError(f"--vtk {args.vtk}: a transient scene writes a ParaView time series: give a .pvd file")
    options = SolveOptions(
        method=args.method,
        order=args.order,
        terms=args.terms,
        spacing=args.spacing,
        nodes=args.nodes,
        kernel=args.kernel,
        rho=parameter,
        h_factor=args.h_factor,
        jitter=args.jitter,
        local_solve=args.local_solve,
        solver=args.solver,
        precision=args.precision,
        share_patterns=args.share_patterns,
        estimate=False,
    )
    progress, on_step = _progress()
    try:
        result = integrate(
            scene,
            options,
            dt=args.dt,
            steps=args.steps,
            integrator=args.integrator or "auto",
            time_order=args.time_order,
            snapshots=SNAPSHOTS if (args.vtk or args.plot) else 0,
            on_step=on_step,
            tolerance=args.tolerance,
        )
    except (KernelError, LocalSystemError, NodeError, SolveError, TransientError) as exc:
        print(f"dtmgen: error: {exc}", file=sys.stderr)
        return 3
    finally:
        if progress is not None:
            progress.stop()
    data = result.as_dict()
    data["warnings"] = list(result.extra.get("warnings", []))
    for warning in data["warnings"]:
        print(f"warning: {warning}", file=sys.stderr)
    print(
        f"{data['scene']}: {data['method']} order {data['order']}, {data['nodes']} nodes, kernel {data['kernel']}; "
        f"t = {data['start']:g} .. {data['stop']:g}"
    )
    print(f"  {result.extra['integrator_choice']}")
    adaptive = data.get("adaptive")
    if adaptive is None:
        print(f"  {data['integrator']} of order {data['time_order']}: {data['steps']} steps of dt = {data['dt']:.6g}")
    else:
        print(
            f"  {data['integrator']} of order {data['time_order']}: {adaptive['accepted']} steps "
            f"(dt {adaptive['dt_min']:.4g} .. {adaptive['dt_max']:.4g}), {adaptive['rejected']} rejected"
        )
    stability = data.get("stability")
    if stability is not None:
        print(
            f"  explicit limit dt <= {stability['limit_dt']:.4g} (taylor order {stability['time_order']}, "
            f"spectral radius {stability['spectral_radius']:.4g})"
        )
    if data["l2_error_percent"] is not None:
        print(f"  L2 error at t = {data['stop']:g}: {data['l2_error_percent']:.6g} %")
    if data.get("energy_drift") is not None:
        print(f"  largest relative energy change {data['energy_drift']:.3g}")
    print("  timings: " + ", ".join(f"{k} {v:.3g} s" for k, v in data["timings"].items()))
    if args.json:
        from .codegen import write_atomic

        write_atomic(args.json, json.dumps(data, indent=2) + "\n")
    if args.vtk:
        from .drivers.time_series import write_time_series

        print(f"  wrote {write_time_series(result, args.vtk)} ({len(result.snapshots)} times)")
    if args.plot:
        from .drivers.time_series import history_plot

        print(f"  wrote {history_plot(result, args.plot)}")
    return 0


def _progress():
    """A rich progress bar on a terminal (stderr), else nothing."""
    if not sys.stderr.isatty():
        return None, None
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    progress = Progress(
        TextColumn("stepping"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} t = {task.fields[t]:.4g}"),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=True,
    )
    task = None

    def on_step(step: int, total: int, t: float) -> None:
        nonlocal task
        if task is None:
            progress.start()
            task = progress.add_task("stepping", total=total, t=t)
        if step % max(1, total // 200) == 0 or step == total:
            progress.update(task, completed=step, t=t)

    return progress, on_step


def verify_transient_scene(args) -> int:
    """``dtmgen verify`` of a transient scene: space and time refinement (drivers/transient_verify.py)."""
    from .drivers.transient_verify import format_transient_study, verify_transient
    from .scene.time import load_transient_scene

    scene = load_transient_scene(args.scene)
    methods = [m for m in args.methods if m not in ("dtm1", "dtm2")] or ["dtm4"]
    say = (lambda text: print(f"  ... {text}", file=sys.stderr)) if not args.quiet else None
    study = verify_transient(scene, methods, args.orders, args.levels, args.spacing, progress=say)
    print(format_transient_study(study))
    return 0
