"""The default support size: wide enough for the local unknowns of the order asked for.

A node's fit needs more neighbours than local unknowns, and the node that has fewest is a corner
of the domain, whose support is the part of a ball inside one orthant. The thesis's supports (rho
= 4 smoothing lengths for the rsgf kernel, Eq. 5.3) serve its orders (2-3); at order 8 a 2D fit
has 17 (reduced) to 45 (full Taylor basis) unknowns, more than the 17 grid points a corner sees at
rho = 4. When the user gives no support size, the kernel's default is widened to the smallest
whole number whose corner support, counted on the grid, holds :data:`NEIGHBOURS_PER_UNKNOWN`
neighbour values per local unknown in 2D and 3D (the ratio at which every case measured has a
well-conditioned corner fit; ``tests/test_support.py``), and one more neighbour than unknowns in
1D (a polynomial fit on distinct points of a line is never singular). An explicit ``rho`` (or shape parameter)
is always used as given, as ``dtmgen reproduce`` does with the thesis's values.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from .kernels import KERNELS

#: Neighbour values (neighbours x fields) per local unknown in a corner node's support.
NEIGHBOURS_PER_UNKNOWN = 1.5
#: The widest default support, in smoothing lengths.
WIDEST = 16


def corner_count(radius: float, dimension: int) -> int:
    """Grid points within ``radius`` (in grid steps) of a corner of the grid, in its orthant."""
    reach = int(math.floor(radius * (1 + 1e-9)))
    axis = np.arange(reach + 1)
    grid = np.stack(np.meshgrid(*([axis] * dimension), indexing="ij"), axis=-1).reshape(-1, dimension)
    return int(np.sum(np.einsum("nd,nd->n", grid, grid) <= (radius * (1 + 1e-9)) ** 2))


def default_parameter(kernel: str, dimension: int, unknowns: int, fields: int, h_factor: float) -> float:
    """The kernel's default support parameter, widened to a whole number that gives a corner node
    enough neighbours for ``unknowns`` local unknowns (module docstring)."""
    spec = KERNELS[kernel]
    value = spec.default
    need = unknowns + 1 if dimension == 1 else NEIGHBOURS_PER_UNKNOWN * unknowns
    for candidate in itertools.chain([value], range(math.ceil(value), WIDEST + 1)):
        radius = spec.radius(float(candidate)) * h_factor  # in grid steps: h = h_factor x spacing
        if corner_count(radius, dimension) * fields >= need:
            return float(candidate)
    return float(WIDEST)
