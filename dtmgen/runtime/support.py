"""The default support: wide enough for the local unknowns of the order asked for.

A node's fit needs more neighbours than local unknowns, and the node that has fewest is a corner
of the domain, whose support is the part of a ball inside one orthant. The thesis's supports (rho
= 4 smoothing lengths for the rsgf kernel, h = the grid spacing; Eq. 5.3) serve its orders (2-3);
at order 8 a 2D fit has 17 (reduced basis) to 45 (full Taylor basis) unknowns, more than the 17
grid points a corner sees at rho = 4. When the user gives no support, the kernel's default
parameter and the smoothing length grow together along :data:`LADDER` to the first step whose
corner support, counted on the grid, holds :data:`NEIGHBOURS_PER_UNKNOWN` neighbour values per
local unknown (one more neighbour than unknowns in 1D, where a polynomial fit on distinct points
of a line is never singular). The smoothing length grows as well as the radius because the rsgf
kernel is a Gaussian of width h cut off at rho h: a wider cut-off alone adds neighbours of weight
e^-16 and below. The ladder and the ratio were chosen from the conditions and observed rates of
ssph, dtm3 and dtm4 at orders 2-8 on diffusion2d and poisson2d (docs/methods.md, "Default
support"). An explicit parameter or h factor is used as given (``dtmgen reproduce`` gives the
thesis's).
"""

from __future__ import annotations

import math
from functools import lru_cache
from math import comb

import numpy as np

from .kernels import KERNELS

#: Neighbour values (neighbours x fields) per local unknown in a corner node's support (2D, 3D).
NEIGHBOURS_PER_UNKNOWN = 1.5
#: Neighbour values per local unknown of the error estimate's reference fits on their nearest
#: supports (dtmgen/drivers/estimate.py, ``nearest_supports``; runtime/memory.py counts them).
REFERENCE_NEIGHBOURS_PER_UNKNOWN = 2.0
#: Steps of the default support: (kernel parameter / its default, h / grid spacing).
LADDER = ((1, 1), (1.25, 1), (1.25, 1.25), (1.5, 1.25), (1.5, 1.5), (2, 1.5), (2, 2), (2.5, 2), (3, 2.5), (4, 3))


#: In 3D a corner's orthant holds 54 grid points at the thesis's rho = 4 where order 2 needs 15:
#: the ladder starts below it there (rho 2.5, 3, 3.5 at h = spacing), so that low orders take the
#: smallest support that serves them (docs/methods.md, "Default support").
LADDER_BELOW_3D = ((0.625, 1), (0.75, 1), (0.875, 1))


#: Candidate grid points beyond which the counts below come from the ball's volume, not from a grid
#: of candidates (a shape parameter of 10^6 would ask for 10^12 of them: 29 TiB).
COUNTED = 10**6


def _ball_volume(radius: float, dimension: int) -> float:
    """Unit cells in a ball of ``radius`` grid steps, less a shell of one step (a lower bound of the
    grid points within it, for the radii past :data:`COUNTED`)."""
    inner = max(radius - math.sqrt(dimension), 0.0)
    return math.pi ** (dimension / 2) / math.gamma(dimension / 2 + 1) * inner**dimension


@lru_cache(maxsize=1024)
def corner_count(radius: float, dimension: int) -> int:
    """Grid points within ``radius`` (in grid steps) of a corner of the grid, in its orthant (counted
    once per radius in a process: every solve and its memory check take the default support)."""
    reach = int(math.floor(radius * (1 + 1e-9)))
    if (reach + 1) ** dimension > COUNTED:
        return int(_ball_volume(radius, dimension) / 2**dimension)
    axis = np.arange(reach + 1)
    grid = np.stack(np.meshgrid(*([axis] * dimension), indexing="ij"), axis=-1).reshape(-1, dimension)
    return int(np.sum(np.einsum("nd,nd->n", grid, grid) <= (radius * (1 + 1e-9)) ** 2))


def default_support(
    kernel: str, dimension: int, unknowns: int, fields: int, parameter: float | None, h_factor: float | None
) -> tuple[float, float]:
    """``(kernel parameter, h factor)``: the given ones, and for those not given the first step of
    :data:`LADDER` (only its parameter steps when the h factor is given) that gives a corner node
    enough neighbours for ``unknowns`` local unknowns (module docstring)."""
    if parameter is not None:
        return float(parameter), 1.0 if h_factor is None else float(h_factor)
    spec = KERNELS[kernel]
    need = unknowns + 1 if dimension == 1 else NEIGHBOURS_PER_UNKNOWN * unknowns
    ladder = LADDER_BELOW_3D + LADDER if dimension == 3 else LADDER
    steps = ladder if h_factor is None else tuple(dict.fromkeys((p, float(h_factor)) for p, _ in ladder))
    for scale, hf in steps:
        candidate = spec.default * scale
        radius = spec.radius(candidate) * hf  # in grid steps: h = hf x spacing
        if corner_count(radius, dimension) * fields >= need:
            return float(candidate), float(hf)
    scale, hf = steps[-1]
    return float(spec.default * scale), float(hf)


def module_unknowns(module) -> int:
    """The local unknowns of a node under a generated ``module``: its free coefficients (``dtm``
    family) or the full Taylor basis's coefficients of every field (``ssph``)."""
    return len(module.FREE) if module.FAMILY == "dtm" else len(module.EXPONENTS) * len(module.FIELDS)


def local_unknowns(scene, order: int, terms: int | None, family: str) -> int:
    """The local unknowns of a node before anything is generated: the full Taylor basis's
    coefficients (``ssph``), less one per PDE relation within the truncation (``dtm``), at most
    ``terms``. (The relations of a system may be fewer if some are implied by others; this count
    is then a lower bound, which is what the checks below need.)"""
    dim, fields = scene.dimension, len(scene.field_names)
    full = fields * comb(order + dim, dim)
    if family == "ssph":
        return full
    relations = 0
    for q in (max(scene.field_orders[i], 0) for i in range(fields)):
        if order >= q:
            relations += comb(order - q + dim, dim)
    free = max(full - relations, 1)
    return min(free, terms) if terms else free


def full_ball_count(radius: float, dimension: int) -> int:
    """Grid points within ``radius`` (in grid steps) of a grid point, in the whole ball."""
    reach = int(math.floor(radius * (1 + 1e-9)))
    if (2 * reach + 1) ** dimension > COUNTED:
        return int(_ball_volume(radius, dimension))
    axis = np.arange(-reach, reach + 1)
    grid = np.stack(np.meshgrid(*([axis] * dimension), indexing="ij"), axis=-1).reshape(-1, dimension)
    return int(np.sum(np.einsum("nd,nd->n", grid, grid) <= (radius * (1 + 1e-9)) ** 2))


def check_support(kernel: str, dimension: int, unknowns: int, fields: int, parameter, h_factor, order: int) -> None:
    """Refuse, before a module is generated, an order no support can serve: the default ladder
    exhausted at a corner, or an explicit support whose whole ball holds fewer neighbour values
    than local unknowns."""
    from .local_algebra import LocalSystemError

    if kernel not in KERNELS:
        return
    spec = KERNELS[kernel]
    if parameter is None:
        rho, hf = default_support(kernel, dimension, unknowns, fields, None, h_factor)
        radius = spec.radius(rho) * hf
        need = unknowns + 1 if dimension == 1 else NEIGHBOURS_PER_UNKNOWN * unknowns
        if corner_count(radius, dimension) * fields < need:
            raise LocalSystemError(
                f"order {order} has {unknowns} local unknowns per node, more than the widest default support "
                f"(rho = {rho:g}, h = {hf:g} x spacing) gives a corner node ({corner_count(radius, dimension)} "
                "neighbours); lower the order, or give --rho and --h-factor yourself"
            )
        return
    radius = spec.radius(float(parameter)) * (1.0 if h_factor is None else float(h_factor))
    if full_ball_count(radius, dimension) * fields < unknowns:
        raise LocalSystemError(
            f"order {order} has {unknowns} local unknowns per node, but a support of rho = {parameter:g} holds at "
            f"most {full_ball_count(radius, dimension)} neighbours of a node; increase rho or the h factor, or lower "
            "the order"
        )


#: Smoothing lengths tried, as multiples of the one given, when a support the user gave refuses a fit:
#: the first that fits every node is named in the refusal's advice.
ADVICE_H_STEPS = (1.25, 1.5, 2.0)


def wider_supports(kernel: str, parameter: float, h_factor: float, chosen: bool) -> list[tuple[float, float]]:
    """Supports to try, in order, after a fit refused for its conditioning at ``(parameter,
    h_factor)``: the later steps of :data:`LADDER` where the support was the default (``chosen`` by
    :func:`default_support`), else the given parameter with the smoothing lengths of
    :data:`ADVICE_H_STEPS` (the runtime names the first that fits in its advice and does not take it
    unasked). A wider smoothing length, not a wider cut-off alone, is what adds neighbours of weight:
    the rsgf kernel is a Gaussian of width h cut off at rho h (module docstring)."""
    if not chosen or kernel not in KERNELS:
        return [(float(parameter), float(h_factor) * step) for step in ADVICE_H_STEPS]
    default = KERNELS[kernel].default
    steps = [(float(default * scale), float(hf)) for scale, hf in LADDER]
    later = [s for s in steps if s[0] >= parameter and s[1] >= h_factor and s != (parameter, h_factor)]
    return later
