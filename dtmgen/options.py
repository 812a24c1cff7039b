"""The options of a solve, in one table: frozen objects built by the front doors (the command line,
the Python call ``dtmgen.solve``), read by the runtime and the drivers, written into every result's
JSON record and carried by the sweeps' configurations.

Each option is a dataclass field whose metadata is its row of the table: the help text, the
command-line flag (``--h-factor`` for ``h_factor`` unless the row names another) and how the flag's
text is read. The command line builds its arguments from these rows (:mod:`dtmgen.cli.arguments`),
so an option is declared once. The sections:

* :class:`SolveOptions`: the space discretisation, the local and global solves, the error estimate,
  Newton's method for nonlinear scenes, and ``time`` (a :class:`TimeOptions`) for transient ones;
* :class:`TimeOptions`: the step, the integrator and its order, the adaptive tolerance;
* :class:`ContinuationOptions`: the parameter a branch is followed in, where it starts and stops,
  and the arclength steps (``dtmgen continue``, :func:`dtmgen.continue_branch`);
* :class:`EigenOptions`: how many eigenvalues an eigen solve finds, and nearest what
  (``dtmgen eigen``, :func:`dtmgen.eigen`).
* :class:`AdaptOptions`: the target of adaptive refinement, its node budget and its marking
  (``dtmgen adapt``, :func:`dtmgen.adapt`).

Every value is checked when the object is made, with a message naming the option and what it
accepts, so a bad option never reaches the node generation or the fits. This module is light (no
SymPy, no SciPy): the command line reads it before it knows which command runs.
"""

from __future__ import annotations

import importlib.util
import math
from dataclasses import MISSING, asdict, dataclass, field, fields, is_dataclass, replace
from typing import Any

from .scene.errors import SceneError

#: The meshless methods (docs/methods.md).
METHODS = ("ssph", "dtm1", "dtm2", "dtm3", "dtm4")
#: How the least-squares fits (ssph, dtm4) are solved.
LOCAL_SOLVES = ("qr", "svd", "normal", "compiled")
#: The global solvers (``auto`` picks by size and structure, docs/architecture.md).
SOLVERS = ("auto", "direct", "banded", "superlu", "gmres", "bicgstab", "amg")
#: The local bases: reduced with the PDE built in (``dtm``), or the full Taylor basis (``ssph``).
FAMILIES = ("dtm", "ssph")
#: The error estimate's reference supports (dtmgen/drivers/estimate.py).
ESTIMATE_SUPPORTS = ("nearest", "default")
#: How the interior of a domain other than a box, a disk or a box minus a disk is filled: ``auto``
#: a lattice where the spacing is one number (its nodes share fits), the advancing front where it
#: varies; ``scattered`` the advancing front everywhere (docs/geometry.md).
FILLS = ("auto", "lattice", "scattered")
#: The precision of the global rows: ``extended`` corrects every fit row in extended precision and
#: refines the solve (:mod:`dtmgen.runtime.refine`); ``auto`` takes it for equations of fourth order
#: and above, whose round-off floor ``2^-53 N^4`` it lowers (docs/methods.md, "Extended precision").
PRECISIONS = ("auto", "double", "extended")
#: The time integrators (``auto`` picks taylor or cn by the stability limit, docs/transient.md).
INTEGRATORS = ("auto", "taylor", "cn", "bdf2", "sdirk3", "sdirk4")
#: The orders of the Taylor integrator (the DTM in time).
TAYLOR_ORDERS = tuple(range(1, 9))
#: The Taylor order ``auto`` and ``taylor`` use unless told.
DEFAULT_TAYLOR_ORDER = 4
#: Implicit integrators and their orders.
IMPLICIT_ORDERS = {"cn": 2, "bdf2": 2, "sdirk3": 3, "sdirk4": 4}


class OptionError(SceneError):
    """An option value that dtmgen refuses; the message names the option and what it accepts
    (a :class:`~dtmgen.scene.SceneError`, so the front doors report both alike)."""


def option(default: Any = MISSING, help: str = "", **row: Any) -> Any:
    """A field of an options section with its row of the table: ``help``; ``flag`` (default
    ``--name-with-dashes``; ``None`` keeps the option off the command line); ``parse`` (how the
    flag's text is read: ``int``, ``float``, ``fraction``, ``positive``, ``positive_int``,
    ``jitter``, ``choice``, ``assignments``); ``choices``; ``negate`` (a flag that sets a boolean to
    False, ``--no-estimate``); ``metavar``."""
    row["help"] = help
    if isinstance(default, dict | list):
        return field(default_factory=lambda: type(default)(default), metadata=row)
    return field(default=default, metadata=row)


@dataclass(frozen=True)
class TimeOptions:
    """How a transient scene is stepped from its start to its stop time (docs/transient.md)."""

    dt: float | None = option(None, "the time step (rounded to whole steps)", parse="positive")
    steps: int | None = option(None, "the number of time steps", parse="positive_int")
    integrator: str = option(
        "auto",
        "taylor (the DTM in time, explicit), cn (Crank-Nicolson), bdf2, sdirk3, sdirk4 (L-stable singly diagonally "
        "implicit Runge-Kutta of orders 3 and 4), or auto (taylor where dt is within its stability limit, else cn)",
        parse="choice",
        choices=INTEGRATORS,
    )
    time_order: int | None = option(
        None, f"the order of taylor ({TAYLOR_ORDERS[0]}-{TAYLOR_ORDERS[-1]}, default 4)", parse="positive_int"
    )
    tolerance: float | None = option(
        None,
        "adaptive steps whose time error estimate at the stop time is at most this (relative; taylor's local "
        "estimate is its series' last term, the implicit integrators' step halving); dt or steps then set only "
        "the first step",
        parse="positive",
    )
    hyperviscosity: float | None = option(
        None,
        "stabilise the growing modes of a hyperbolic problem's space operator: a damping of the grid-scale modes, "
        "GAMMA times the system's spectral radius times the residual of each node's local fit (docs/transient.md)",
        parse="positive",
        metavar="GAMMA",
    )
    snapshots: int = option(0, "states kept for a time series (evenly spaced, the last always)", flag=None)

    def __post_init__(self) -> None:
        _choice("integrator", self.integrator, INTEGRATORS)
        _positive_numbers(self, ("dt", "hyperviscosity"))
        _positive_integers(self, ("steps", "time_order"))
        if self.dt is not None and self.steps is not None:
            raise OptionError("give dt or steps, not both")
        if self.time_order is not None and self.time_order not in TAYLOR_ORDERS:
            raise OptionError(
                f"time_order must be one of {list(TAYLOR_ORDERS)} (taylor's orders), got {self.time_order}"
            )
        if self.tolerance is not None and not (_number(self.tolerance) and 0 < self.tolerance < 1):
            raise OptionError(f"tolerance must be a number in (0, 1), got {self.tolerance!r}")
        if isinstance(self.snapshots, bool) or not isinstance(self.snapshots, int) or self.snapshots < 0:
            raise OptionError(f"snapshots must be a whole number of at least 0, got {self.snapshots!r}")

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class EigenOptions:
    """Which eigenvalues an eigen solve finds (:func:`dtmgen.eigen`, docs/eigen.md)."""

    count: int = option(6, "the eigenvalues wanted (default 6)", parse="positive_int")
    near: float | None = option(
        None,
        "the shift the eigenvalues are nearest (default: nearest 0, the lowest of a positive spectrum)",
        parse="float",
    )

    def __post_init__(self) -> None:
        _positive_integers(self, ("count",))
        if self.near is not None and not _number(self.near):
            raise OptionError(f"near must be a finite number (the shift nearest the eigenvalues), got {self.near!r}")

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class SolveOptions:
    """How to discretise and solve a scene.

    ``order`` None is the PDE's order, at least 2; ``spacing`` or ``nodes`` (exactly one, unless a
    node set is given to the solve) sets the uniform grid; ``rho`` is the kernel's parameter (the
    support radius in smoothing lengths, or the shape parameter d of the CSRBF kernels: ``--shape-d``
    on the command line) and ``h_factor`` the smoothing length over the grid spacing, both chosen to
    fit the order when None (docs/methods.md, "Default support"); ``jitter`` moves interior nodes by
    up to that fraction of the spacing. ``estimate`` and ``strict``: the error estimate of every
    result (docs/estimates.md) and whether its warnings are an error. A nonlinear scene is solved by
    Newton's method (:mod:`dtmgen.drivers.newton`): ``initial`` maps field names to expressions of
    the coordinates (the first iterate; default the scene's ``[guess]`` table, else zero; the key
    ``""`` names a scene's only field), ``newton_tol`` bounds the scaled residual of the local
    relations at convergence and ``max_newton`` the iterations. ``precision`` is that of the global
    rows of a linear solve (:data:`PRECISIONS`). ``time`` steps a transient scene (None: the defaults
    of :class:`TimeOptions`; refused on a steady scene); ``eigen`` says which eigenvalues an eigen
    solve finds (None: the defaults of :class:`EigenOptions`)."""

    method: str = option(
        "dtm3",
        "ssph, dtm3, dtm4: consistent on every node set, order and equation dtmgen solves; dtm2: on uniform grids "
        "to order 4, constant coefficients, second order (it warns elsewhere); dtm1: not consistent, kept for the "
        "thesis's tables (it warns)",
        parse="choice",
        choices=METHODS,
    )
    order: int | None = option(
        None, "total degree p of the local expansion (default: the PDE's order, at least 2)", parse="positive_int"
    )
    terms: int | None = option(None, "keep the first n free coefficients (DTM methods)", parse="positive_int")
    spacing: float | str | None = option(
        None,
        "node spacing: a number (e.g. 0.25 or 1/15; a uniform grid on a box, disk or plate) or an expression of the "
        'coordinates for a varying density ("0.005 + 0.1*sqrt(x^2 + y^2)"; docs/geometry.md)',
        parse="spacing",
    )
    nodes: int | None = option(None, "uniform grid whose total count is closest to N", parse="positive_int")
    kernel: str = option("rsgf", "weight function (default: rsgf, the revised super Gauss function)")
    rho: float | None = option(
        None,
        "support radius in units of h (rsgf and Eq. 2.7-2.11 kernels; default: the kernel's, widened with h to fit "
        "the local unknowns of the order, docs/methods.md 'Default support'); the CSRBF kernels of Table 6.1 take "
        "--shape-d instead",
        parse="positive",
    )
    h_factor: float | None = option(
        None,
        "smoothing length h = C x spacing (default 1 with an explicit --rho or --shape-d, else chosen with rho)",
        parse="positive",
    )
    jitter: float = option(
        0.0, "move interior nodes by up to this fraction of the spacing (0 <= J < 0.5)", parse="jitter"
    )
    local_solve: str = option(
        "qr",
        "weighted least squares by QR (default; the SVD where a node's fit is rank-deficient), by the thesis's "
        "normal equations (Cholesky, faster on scattered nodes; QR where a node's fit is too ill-conditioned "
        "for them), or by SVD; compiled = the normal equations by a compiled per-node kernel (needs numba: "
        "pip install 'dtmgen[fast]')",
        parse="choice",
        choices=LOCAL_SOLVES,
    )
    solver: str = option(
        "auto",
        "global solver: auto = direct LU up to 5e4 unknowns (GMRES + AMG instead for one second-order field where the "
        "LU's band makes it the dearer, as on 3D grids), above GMRES + AMG (one field) or GMRES + ILU (systems), "
        "a direct LU where those do not converge (up to 2e5 unknowns); direct = LAPACK banded LU where its band (a "
        "uniform grid's order, else RCM) is narrow, SuperLU otherwise (banded, superlu force one)",
        parse="choice",
        choices=SOLVERS,
    )
    share_patterns: bool = option(
        True,
        "fit every node at its own offsets (slower; nodes with the same neighbour pattern share one by default)",
        flag="--no-pattern-sharing",
        negate=True,
    )
    share_mirrors: bool = option(
        True,
        "fit mirror-image neighbour patterns (signed permutations of the axes that leave the local basis unchanged) "
        "each on its own (slower; by default one fit per class, mapped exactly to the others)",
        flag="--no-mirror-sharing",
        negate=True,
    )
    max_condition: float = option(
        1e12, "largest condition number of a local system that is solved (default 1e12)", parse="positive"
    )
    residual_tolerance: float = option(
        1e-8, "largest backward error of the global solve that is accepted (default 1e-8)", parse="positive"
    )
    family: str | None = option(
        None,
        "local basis: dtm (reduced, the PDE built in) or ssph (the full Taylor basis, the PDE collocated); default "
        "by the method",
        parse="choice",
        choices=FAMILIES,
    )
    estimate: bool = option(
        True,
        "skip the error estimate (a second solve of higher order on the same nodes, 1-3x the time of the solve, "
        "docs/estimates.md)",
        flag="--no-estimate",
        negate=True,
    )
    estimate_support: str = option(
        "nearest",
        "the error estimate's reference supports: nearest (each node's nearest neighbours, two values per local "
        "unknown, within the default support of the reference's order) or default (that support whole, slower); "
        "docs/estimates.md",
        parse="choice",
        choices=ESTIMATE_SUPPORTS,
    )
    strict: bool = option(
        False,
        "exit with status 4 when the result has warnings (a large estimated error, an inconsistent method or fit, a "
        "lost accuracy); the outputs asked for are still written",
    )
    newton_tol: float = option(1e-10, "Newton's scaled residual tolerance (default 1e-10)", parse="positive")
    max_newton: int = option(30, "most Newton iterations (default 30)", parse="positive_int")
    initial: dict[str, str] | None = option(
        None,
        "first Newton iterate of a field, an expression of the coordinates and parameters (repeat per field; "
        "default the scene's [guess] table, else 0)",
        parse="assignments",
        metavar="[FIELD=]EXPR",
    )
    precision: str = option(
        "auto",
        "the global rows' precision: extended corrects each fit row in extended precision and refines the solve, "
        "lowering the round-off floor of high-order equations (auto: for fourth order and above)",
        parse="choice",
        choices=PRECISIONS,
    )
    fill: str = option(
        "auto",
        "interior: auto = a lattice at one spacing (the grid on a box, disk or plate), the advancing front where the "
        "spacing varies; scattered = the advancing front everywhere",
        parse="choice",
        choices=FILLS,
    )
    seed: int = option(0, "seed of the node generation's random turns (default 0)", parse="non_negative_int")
    time: TimeOptions | None = option(None, "a transient scene's time stepping", flag=None)
    eigen: EigenOptions | None = option(None, "an eigen solve's eigenvalues wanted", flag=None)

    def __post_init__(self) -> None:
        _choice("method", self.method, METHODS)
        _choice("local_solve", self.local_solve, LOCAL_SOLVES)
        if self.local_solve == "compiled" and importlib.util.find_spec("numba") is None:
            raise OptionError(
                "local_solve 'compiled' needs numba, which is not installed: pip install numba "
                "(or pip install 'dtmgen[fast]'), or choose local_solve 'normal' (the same fit by numpy)"
            )
        _choice("solver", self.solver, SOLVERS)
        _choice("precision", self.precision, PRECISIONS)
        if self.family is not None:
            _choice("family", self.family, FAMILIES)
        _positive_integers(self, ("order", "terms", "nodes", "max_newton"))
        _positive_numbers(self, ("rho", "h_factor", "max_condition", "residual_tolerance", "newton_tol"))
        _choice("fill", self.fill, FILLS)
        _choice("estimate_support", self.estimate_support, ESTIMATE_SUPPORTS)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise OptionError(f"seed must be a non-negative integer, got {self.seed!r}")
        if isinstance(self.spacing, str):
            if not self.spacing.strip():
                raise OptionError("spacing is empty: give a number or an expression of the coordinates")
            if self.jitter:
                raise OptionError("jitter moves the nodes of a uniform grid: give a number as the spacing")
        elif self.spacing is not None and not (_number(self.spacing) and self.spacing > 0):
            raise OptionError(f"spacing must be a positive finite number (or an expression), got {self.spacing!r}")
        if not (_number(self.jitter) and 0 <= self.jitter < 0.5):
            raise OptionError(f"jitter must be a fraction of the spacing in [0, 0.5), got {self.jitter!r}")
        if self.spacing is not None and self.nodes is not None:
            raise OptionError("give spacing or nodes, not both")
        if self.jitter and self.spacing is None:
            raise OptionError("jitter needs spacing (a jittered grid starts from the uniform grid of that spacing)")
        pairs = self.initial.items() if isinstance(self.initial, dict) else ()
        if self.initial is not None and not (
            isinstance(self.initial, dict) and all(isinstance(k, str) and isinstance(v, str) for k, v in pairs)
        ):
            raise OptionError(f"initial must map field names to expressions (strings), got {self.initial!r}")
        if not isinstance(self.kernel, str):
            raise OptionError(f"kernel must be a kernel's name, got {self.kernel!r}")
        if self.time is not None and not isinstance(self.time, TimeOptions):
            raise OptionError(f"time must be a TimeOptions, got {type(self.time).__name__}")
        if self.eigen is not None and not isinstance(self.eigen, EigenOptions):
            raise OptionError(f"eigen must be an EigenOptions, got {type(self.eigen).__name__}")

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    def as_dict(self) -> dict:
        """The options as the JSON record writes them (``time`` as its own table, or None)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> SolveOptions:
        """The inverse of :meth:`as_dict` (a JSON record's ``options``)."""
        data = dict(data)
        if data.get("time") is not None:
            data["time"] = TimeOptions(**data["time"])
        if data.get("eigen") is not None:
            data["eigen"] = EigenOptions(**data["eigen"])
        return cls(**data)

    def but(self, **changes: Any) -> SolveOptions:
        """A copy with some fields changed (checked like a new object)."""
        return replace(self, **changes)


@dataclass(frozen=True)
class ContinuationOptions:
    """Pseudo-arclength continuation of a nonlinear scene's branch in one of its parameters
    (:mod:`dtmgen.drivers.continuation`)."""

    parameter: str = option(
        MISSING, "the scene parameter to follow the branch in (e.g. lam)", required=True, metavar="NAME"
    )
    stop: float = option(MISSING, "end the branch where the parameter reaches this", parse="float", required=True)
    start: float | None = option(None, "the parameter's first value (default: the scene's value)", parse="float")
    step: float | None = option(
        None, "first arclength step (default a twentieth of |stop - start|; it adapts)", parse="positive"
    )
    max_steps: int = option(200, "most branch points (default 200)", parse="positive_int")
    max_norm: float = option(5.0, "end the branch where norm_inf passes this (default 5)", parse="positive")

    def __post_init__(self) -> None:
        if not isinstance(self.parameter, str) or not self.parameter:
            raise OptionError(f"parameter must name a scene parameter, got {self.parameter!r}")
        for name in ("stop", "start"):
            value = getattr(self, name)
            if value is not None and not (_number(value) and math.isfinite(value)):
                raise OptionError(f"{name} must be a finite number, got {value!r}")
        if self.start is not None and self.start == self.stop:
            raise OptionError(f"start and stop are both {self.stop:g}: a branch needs an interval")
        _positive_numbers(self, ("step", "max_norm"))
        _positive_integers(self, ("max_steps",))

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class AdaptOptions:
    """Adaptive refinement driven by the error estimate (:mod:`dtmgen.drivers.adapt`,
    docs/adaptivity.md): refine until the estimated error, in the integral L2 norm, is at most
    ``target`` percent, or ``max_nodes`` or ``max_iterations`` are spent."""

    target: float = option(
        MISSING,
        "the estimated error to reach, in percent (the L2 norm over the domain, relative)",
        parse="float",
        required=True,
        metavar="PERCENT",
    )
    max_nodes: int = option(200_000, "the node budget: no node set beyond this (default 200000)", parse="positive_int")
    max_iterations: int = option(30, "most iterations (default 30)", parse="positive_int")
    theta: float = option(
        0.5,
        "Doerfler's bulk fraction: refine the fewest nodes carrying this fraction of the squared estimate "
        "(0 < theta <= 1, default 0.5)",
        parse="float",
    )
    coarsen: float = option(
        0.1,
        "coarsen where a node's estimated error is below this fraction of its even share of the target "
        "(default 0.1; 0 never coarsens)",
        parse="float",
    )
    uniform: bool = option(
        True, "skip the uniform grids solved for the comparison line", flag="--no-uniform", negate=True
    )

    def __post_init__(self) -> None:
        if not (_number(self.target) and self.target > 0):
            raise OptionError(f"target must be a positive percentage, got {self.target!r}")
        _positive_integers(self, ("max_nodes", "max_iterations"))
        if not (_number(self.theta) and 0 < self.theta <= 1):
            raise OptionError(f"theta must be a fraction in (0, 1], got {self.theta!r}")
        if not (_number(self.coarsen) and 0 <= self.coarsen < 1):
            raise OptionError(f"coarsen must be a fraction in [0, 1), got {self.coarsen!r}")

    def as_dict(self) -> dict:
        return asdict(self)


def command_line(options: object, *, rho_flag: str = "--rho") -> list[str]:
    """The flags that give ``options`` (an object of a section above) back on the command line: each
    row whose value is not the table's default, by the row's flag, and a section inside (``time``,
    ``eigen``) by its own rows. ``rho_flag``: ``--shape-d`` for a kernel whose parameter is the
    CSRBF shape ``d`` (the command line takes ``rho`` under that name for those kernels)."""
    words: list[str] = []
    for row in fields(options):
        value = getattr(options, row.name)
        if is_dataclass(value):
            words += command_line(value, rho_flag=rho_flag)
            continue
        flag = row.metadata.get("flag", "--" + row.name.replace("_", "-"))
        if row.default is not MISSING:
            default = row.default
        elif row.default_factory is not MISSING:
            default = row.default_factory()
        else:
            default = MISSING
        if flag is None or value == default:
            continue
        if row.name == "rho":
            flag = rho_flag
        if isinstance(value, bool):  # a store_true flag, or a negated one (--no-estimate) where False
            words.append(flag)
        elif isinstance(value, dict):  # assignments: --initial u=EXPR, one per entry
            for name, expr in value.items():
                words += [flag, f"{name}={expr}"]
        elif value is not None:
            words += [flag, repr(value) if isinstance(value, float) else str(value)]
    return words


def _number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _positive_numbers(options: object, names: tuple[str, ...]) -> None:
    for name in names:
        value = getattr(options, name)
        if value is not None and not (_number(value) and value > 0):
            raise OptionError(f"{name} must be a positive finite number, got {value!r}")


def _positive_integers(options: object, names: tuple[str, ...]) -> None:
    for name in names:
        value = getattr(options, name)
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
            raise OptionError(f"{name} must be a positive integer, got {value!r}")


def _choice(name: str, value: object, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise OptionError(f"unknown {name} {value!r}; choose one of {list(allowed)}")
