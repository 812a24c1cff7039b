"""The generated modules committed in ``generated/`` for the shipped thesis scenes.

Each entry is (scene, family, order, terms). The thesis's "N terms" in 1D (Tables 5.1-5.4)
is the full expansion of order N - 1; its 6-term reduced Laplace basis (Eq. 5.12) is order 3
with 6 free terms; its 6-term quadratic bases (Eq. 5.18, 5.43) are order 2. The last entries show
the modules of a fourth-order equation, of coordinate-dependent coefficients and of nonlinear
equations.
"""

from __future__ import annotations

SHIPPED_MODULES: tuple[tuple[str, str, int, int | None], ...] = (
    *(("bvp1d", family, order, None) for family in ("dtm", "ssph") for order in (2, 3, 4, 5)),
    ("laplace2d", "dtm", 2, None),
    ("laplace2d", "dtm", 3, 6),
    ("laplace2d", "ssph", 2, None),
    ("poisson2d", "dtm", 2, None),
    ("poisson2d", "dtm", 8, None),
    ("poisson2d", "ssph", 2, None),
    ("plate", "dtm", 2, None),
    ("plate", "ssph", 2, None),
    ("kirsch", "dtm", 4, None),
    ("kirsch", "ssph", 2, None),
    # beyond the thesis: fourth-order equations and coordinate-dependent coefficients
    ("beam", "dtm", 6, None),
    ("biharmonic2d", "dtm", 6, None),
    ("diffusion2d", "dtm", 4, None),
    ("diffusion2d", "ssph", 4, None),
    ("graded_plate", "dtm", 4, None),
    # nonlinear scenes: relation residuals, their exact Jacobian and the linearised reduction
    ("bratu2d", "dtm", 4, None),
    ("minimal_surface", "dtm", 4, None),
)
