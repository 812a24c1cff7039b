"""The direct solvers on dtmgen's global systems, one study at a time or all of them.

    python benchmarks/run.py direct_solvers [--set study=STUDY]

The studies (docs/benchmarks.md, "Why the defaults are what they are"), each on the
row-equilibrated matrices of real discretisations, the variants in one run:

* ``pick``: the whole ``solve_linear`` (factorisation, solve, 1-norm condition estimate,
  residual) with LAPACK's banded LU forced and with SuperLU forced, and what ``direct`` picks;
  the band is that of the order the solve uses (a uniform grid's own band order, else reverse
  Cuthill-McKee). Best of three below 2 x 10^4 unknowns, one run above. The jittered DTM-II case at
  2.3 x 10^4 unknowns takes SuperLU about three minutes. This is where ``BAND_LIMIT_BYTES`` comes
  from.
* ``ordering``: SuperLU's column orderings, COLAMD (its default) against minimum degree on
  ``A^T + A`` (the runtime's): factor time, fill, residual.
* ``superlu-mode``: SuperLU with the runtime's ordering in its default and its symmetric mode
  (``SUPERLU_OPTIONS``).
* ``band-order``: a tensor grid's own band order (``Lattice.band_order``) against RCM for the
  banded LU, best of 20 (5 above 10^4 unknowns), alternating.
* ``condition``: the banded LU's condition estimate, LAPACK's ``dgbcon`` against
  ``condition.inverse_norm_1`` on plain ``dgbtrs`` solves (the same algorithm), BLAS on one thread.
* ``auto``: on one field below ``DIRECT_LIMIT`` unknowns, the direct solve (the banded LU where the
  band takes it) against AMG-GMRES to ``AUTO_KRYLOV_TOLERANCE``, alternated, best of three (one
  above 2 x 10^4 unknowns), with the banded LU's multiply-adds per stored entry and what ``auto``
  picks: this is where ``KRYLOV_WORK_PER_ENTRY`` and ``KRYLOV_FIXED_WORK`` come from.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse.linalg as spla
from scipy.linalg import lapack
from threadpoolctl import threadpool_limits

from benchmarks.suite import Report, best_ms, door_arguments, thesis_sized
from dtmgen.runtime import discretise, jittered_grid, threads, uniform_grid
from dtmgen.runtime.condition import inverse_norm_1
from dtmgen.runtime.linear import (
    AUTO_KRYLOV_TOLERANCE,
    BAND_LIMIT_BYTES,
    BAND_MIN_DENSITY,
    FORCED_BAND_LIMIT_BYTES,
    PLAIN_SOLVE_WORK,
    SUPERLU_OPTIONS,
    auto_takes_krylov,
    band_widths,
    banded_form,
    norm_1,
    solve_linear,
    unknown_order,
)
from dtmgen.scene import load_scene

QUICK = "every study on its systems below 2000 unknowns, one repeat (two or three where a best is taken)"
QUICK_UNKNOWNS = 2_000


def plate_grid(counts):
    plate = load_scene("plate")
    return dict(scene=plate, nodes=uniform_grid(plate, counts=counts))


def jittered(name, spacing, jitter):
    scene = load_scene(name)
    return dict(scene=scene, nodes=jittered_grid(scene, spacing, jitter))


#: study -> [(label, unknowns (about), options for discretise, made on demand)]
CASES = {
    "pick": [
        *[
            (f"poisson2d {m} p={o}", n, lambda m=m, o=o, n=n: dict(scene="poisson2d", method=m, order=o, nodes=n))
            for m, o in (("ssph", 2), ("dtm3", 2), ("dtm4", 4))
            for n in (629, 5_000, 15_000, 40_000)
        ],
        ("laplace2d dtm1 p=3", 629, lambda: dict(scene="laplace2d", method="dtm1", order=3, terms=6, spacing=0.25)),
        *[
            (f"plate {m} p=2", 2 * c[0] * c[1], lambda m=m, c=c: dict(**plate_grid(c), method=m, order=2))
            for m in ("ssph", "dtm2", "dtm3")
            for c in ((31, 7), (61, 13))
        ],
        ("poisson2d dtm2 p=2", 629, lambda: dict(scene="poisson2d", method="dtm2", order=2, spacing=0.25)),
        ("poisson2d dtm2 p=2", 3_000, lambda: dict(scene="poisson2d", method="dtm2", order=2, nodes=3_000)),
        ("poisson2d dtm2 p=2", 40_000, lambda: dict(scene="poisson2d", method="dtm2", order=2, nodes=40_000)),
        ("poisson2d dtm2 jitter", 5_763, lambda: dict(**jittered("poisson2d", 0.08, 0.3), method="dtm2", order=2)),
        ("poisson2d dtm2 jitter", 22_826, lambda: dict(**jittered("poisson2d", 0.04, 0.3), method="dtm2", order=2)),
        *[
            (
                "poisson2d ssph rho=6",
                n,
                lambda n=n: dict(scene="poisson2d", method="ssph", order=2, nodes=n, rho=6.0),
            )
            for n in (20_000, 40_000)
        ],
        (
            "poisson2d dtm3 rho=3",
            49_000,
            lambda: dict(scene="poisson2d", method="dtm3", order=2, nodes=49_000, rho=3.0),
        ),
        ("poisson2d ssph p=2", 49_000, lambda: dict(scene="poisson2d", method="ssph", order=2, nodes=49_000)),
        ("poisson2d dtm3 jitter", 15_355, lambda: dict(**jittered("poisson2d", 0.049, 0.2), method="dtm3", order=2)),
        ("poisson2d dtm3 jitter", 40_334, lambda: dict(**jittered("poisson2d", 0.03, 0.2), method="dtm3", order=2)),
        *[
            (
                "poisson3d dtm4 p=2",
                n,
                lambda n=n: dict(scene="poisson3d", method="dtm4", order=2, nodes=n, rho=2.5),
            )
            for n in (1_000, 8_000, 15_625, 27_000)
        ],
        (
            "poisson3d dtm4 jitter",
            1_000,
            lambda: dict(**jittered("poisson3d", 1 / 9, 0.2), method="dtm4", order=2, rho=2.5),
        ),
    ],
    "ordering": [
        *[
            (f"poisson2d {m} p={o}", n, lambda m=m, o=o, n=n: dict(scene="poisson2d", method=m, order=o, nodes=n))
            for m, o in (("ssph", 2), ("dtm3", 2), ("dtm4", 4))
            for n in (629, 5_000, 20_000, 50_000)
        ],
        ("poisson2d dtm2 p=2", 629, lambda: dict(scene="poisson2d", method="dtm2", order=2, spacing=0.25)),
        ("poisson2d dtm2 p=2", 3_000, lambda: dict(scene="poisson2d", method="dtm2", order=2, nodes=3_000)),
        *[
            (f"plate {m} p=2", 1_586, lambda m=m: dict(**plate_grid((61, 13)), method=m, order=2))
            for m in ("ssph", "dtm2", "dtm3")
        ],
        (
            "poisson3d dtm4 p=2",
            8_000,
            lambda: dict(scene="poisson3d", method="dtm4", order=2, nodes=8_000, rho=2.5),
        ),
    ],
    "superlu-mode": [
        ("poisson2d ssph 629", 629, lambda: dict(scene="poisson2d", method="ssph", order=2, spacing=0.25)),
        ("poisson2d dtm3 1.5e4", 15_000, lambda: dict(scene="poisson2d", method="dtm3", order=2, nodes=15_000)),
        ("poisson2d ssph 4e4", 40_000, lambda: dict(scene="poisson2d", method="ssph", order=2, nodes=40_000)),
        (
            "poisson2d dtm3 rho3 4.9e4",
            49_000,
            lambda: dict(scene="poisson2d", method="dtm3", order=2, nodes=49_000, rho=3.0),
        ),
        ("plate dtm2 793", 1_586, lambda: dict(**plate_grid((61, 13)), method="dtm2", order=2)),
        ("plate ssph 793", 1_586, lambda: dict(**plate_grid((61, 13)), method="ssph", order=2)),
        ("jittered dtm3 1.5e4", 15_355, lambda: dict(**jittered("poisson2d", 0.049, 0.2), method="dtm3", order=2)),
        ("jittered dtm3 4e4", 40_334, lambda: dict(**jittered("poisson2d", 0.03, 0.2), method="dtm3", order=2)),
        ("jittered ssph 1.5e4", 15_355, lambda: dict(**jittered("poisson2d", 0.049, 0.2), method="ssph", order=2)),
        (
            "poisson3d dtm4 8000",
            8_000,
            lambda: dict(scene="poisson3d", method="dtm4", order=2, nodes=8_000, rho=2.5),
        ),
    ],
    "band-order": [
        ("laplace2d ssph", 629, lambda: dict(scene="laplace2d", method="ssph", order=2, spacing=0.25)),
        ("laplace2d dtm3", 629, lambda: dict(scene="laplace2d", method="dtm3", order=3, terms=6, spacing=0.25)),
        ("laplace2d dtm2", 629, lambda: dict(scene="laplace2d", method="dtm2", order=3, terms=6, spacing=0.25)),
        *[
            (f"plate {m}", 1_586, lambda m=m: dict(**plate_grid((61, 13)), method=m, order=2))
            for m in ("ssph", "dtm3", "dtm2")
        ],
        ("poisson2d dtm3", 5_000, lambda: dict(scene="poisson2d", method="dtm3", order=2, nodes=5_000)),
        ("poisson3d dtm4", 3_000, lambda: dict(scene="poisson3d", method="dtm4", order=2, nodes=3_000)),
    ],
    "condition": [
        *[
            (label, 629 if "629" in label else 1_586, lambda s=s, o=o: dict(scene=s, **o))
            for label, s, o in thesis_sized()
        ],
        ("poisson2d dtm3, 10^4", 10_000, lambda: dict(scene="poisson2d", method="dtm3", order=2, nodes=10_000)),
        ("poisson2d dtm3, 2x10^4", 20_000, lambda: dict(scene="poisson2d", method="dtm3", order=2, nodes=20_000)),
    ],
    "auto": [
        *[
            (f"poisson2d {m} p={o}", n, lambda m=m, o=o, n=n: dict(scene="poisson2d", method=m, order=o, nodes=n))
            for m, o in (("dtm4", 2), ("dtm4", 4), ("dtm4", 8), ("dtm3", 2), ("ssph", 2), ("ssph", 4))
            for n in (2_500, 6_000, 12_000, 25_000, 45_000)
        ],
        *[
            (f"jittered {m} p={o}", n, lambda m=m, o=o, h=h: dict(**jittered("poisson2d", h, 0.2), method=m, order=o))
            for m, o in (("dtm3", 2), ("dtm4", 4), ("ssph", 2))
            for n, h in ((5_763, 0.08), (22_826, 0.04))
        ],
        *[
            (f"diffusion2d dtm4 p={o}", n, lambda o=o, n=n: dict(scene="diffusion2d", method="dtm4", order=o, nodes=n))
            for o in (2, 4)
            for n in (6_000, 25_000)
        ],
        *[
            (f"poisson3d {m} p={o}", n, lambda m=m, o=o, n=n: dict(scene="poisson3d", method=m, order=o, nodes=n))
            for m, o in (("dtm4", 2), ("dtm4", 4), ("ssph", 2))
            for n in (1_000, 3_375, 8_000, 15_625)
        ],
        ("jittered 3D dtm4 p=2", 3_375, lambda: dict(**jittered("poisson3d", 1 / 14, 0.2), method="dtm4", order=2)),
    ],
}


def band_of(d, order=True):
    """``(permutation, kl, ku, band)`` of the matrix in the solve's order (``order``) or RCM's."""
    unknowns = unknown_order(d.band_order, d.basis.fields) if order else None
    return banded_form(d.matrix, None, unknowns)


def timed_solve(d, solver: str, repeats: int, band_order=True):
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = solve_linear(
            d.matrix,
            d.rhs,
            solver,
            fields=d.basis.fields,
            family=d.family,
            band_order=d.band_order if band_order else None,
        )
        times.append(time.perf_counter() - start)
    return min(times), result


def pick(report: Report, label, d) -> None:
    A, fields = d.matrix, d.basis.fields
    n = A.shape[0]
    _, kl, ku, band = band_of(d)
    mib = band.nbytes / 2**20
    del band
    repeats = 1 if report.quick else 3 if n < 20_000 else 1
    t_super, r_super = timed_solve(d, "superlu", repeats)
    picks = solve_linear(A, d.rhs, "direct", fields=fields, band_order=d.band_order).solver
    if mib <= FORCED_BAND_LIMIT_BYTES / 2**20:  # wider bands are refused even when forced
        t_band, r_band = timed_solve(d, "banded", repeats)
        cells = f"{1e3 * t_band:>10.1f} {1e3 * t_super:>10.1f} {t_super / t_band:>6.2f} | {r_band.residual:>8.1e}"
        scale = np.abs(r_super.values).max()
        np.testing.assert_allclose(r_band.values, r_super.values, rtol=0, atol=1e-8 * scale)
        name = f"pick {label}, {n} unknowns: superlu / banded"
        report.figure(name, t_super / t_band, "x", f"band {mib:.1f} MiB; direct picks {picks}")
        if picks == "banded":
            report.target(name, ">=", 1.0, "direct picks the banded LU where it is the faster")
    else:
        cells = f"{'-':>10} {1e3 * t_super:>10.1f} {'-':>6} | {'-':>8}"
        report.figure(f"pick {label}, {n} unknowns: superlu", t_super, "s", f"band {mib:.0f} MiB, over the limit")
    print(
        f"{label:<22} {n:>8} {A.nnz / n / fields:>7.1f} {kl:>5} {mib:>8.1f} | "
        f"{cells} {r_super.residual:>8.1e} | {picks}",
        flush=True,
    )


def ordering(report: Report, label, d) -> None:
    A, b = d.matrix.tocsc(), d.rhs
    cells, times = [], []
    for spec in ("COLAMD", "MMD_AT_PLUS_A"):
        best = np.inf
        for _ in range(3 if A.shape[0] < 10_000 and not report.quick else 1):
            start = time.perf_counter()
            lu = spla.splu(A, permc_spec=spec)
            best = min(best, time.perf_counter() - start)
        x = lu.solve(b)
        residual = np.linalg.norm(A @ x - b) / np.linalg.norm(b)
        times.append(best)
        cells.append(f"{best * 1e3:9.1f} {(lu.L.nnz + lu.U.nnz) / A.nnz:5.1f} {residual:8.1e}")
    print(
        f"{label:<22} {A.shape[0]:>8} {A.nnz:>9} | " + " | ".join(cells) + f" | {times[0] / times[1]:6.2f}", flush=True
    )
    report.figure(f"ordering {label}, {A.shape[0]} unknowns: COLAMD / MMD", times[0] / times[1], "x")


def superlu_mode(report: Report, label, d) -> None:
    A, b = d.matrix.tocsc(), d.rhs
    best = {}
    for _ in range(2 if A.shape[0] < 20_000 and not report.quick else 1):
        for name, options in (("default", {}), ("symmetric", SUPERLU_OPTIONS)):
            start = time.perf_counter()
            lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", options=options)
            x = lu.solve(b)
            run = (
                time.perf_counter() - start,
                (lu.L.nnz + lu.U.nnz) / A.nnz,
                np.linalg.norm(A @ x - b) / np.linalg.norm(b),
            )
            if name not in best or run[0] < best[name][0]:
                best[name] = run
    (t0, f0, r0), (t1, f1, r1) = best["default"], best["symmetric"]
    print(
        f"{label:<26} {A.shape[0]:>8} | {t0 * 1e3:>10.1f} {f0:>5.1f} {r0:>8.1e} | "
        f"{t1 * 1e3:>12.1f} {f1:>5.1f} {r1:>8.1e} "
        f"| {t0 / t1:>5.2f}",
        flush=True,
    )
    report.figure(f"superlu-mode {label}, {A.shape[0]} unknowns: default / symmetric", t0 / t1, "x")


def band_order(report: Report, label, d) -> None:
    n = d.matrix.shape[0]
    kl_rcm, kl_grid = band_of(d, order=False)[1], band_of(d)[1]
    best = {"rcm": np.inf, "grid": np.inf}
    results = {}
    for _ in range(2 if report.quick else 20 if n < 10_000 else 5):
        for name, grid in (("rcm", False), ("grid", True)):
            t, results[name] = timed_solve(d, "banded", 1, band_order=grid)
            best[name] = min(best[name], t)
    scale = np.abs(results["rcm"].values).max()
    assert np.allclose(results["grid"].values, results["rcm"].values, rtol=0, atol=1e-8 * scale)
    print(
        f"{label:<18} {n:>8} | {kl_rcm:>6} {kl_grid:>7} | {best['rcm'] * 1e3:>8.2f} {best['grid'] * 1e3:>8.2f} "
        f"{best['rcm'] / best['grid']:>8.2f}",
        flush=True,
    )
    name = f"band-order {label}, {n} unknowns: RCM / grid order"
    report.figure(name, best["rcm"] / best["grid"], "x", f"kl {kl_rcm} (RCM) against {kl_grid} (grid)")
    report.target(name, ">=", 1.0, "a uniform grid's banded LU runs in the grid's own band order")


def condition(report: Report, label, d) -> None:
    matrix, n = d.matrix, d.matrix.shape[0]
    _, kl, ku, band = band_of(d)
    repeats = 3 if report.quick else 20 if n < 5000 else 5
    with threadpool_limits(1, user_api="blas"):
        t_trf = best_ms(lambda: lapack.dgbtrf(band.copy(order="F"), kl, ku, overwrite_ab=1), repeats)
        t_trf -= best_ms(lambda: band.copy(order="F"), repeats)
        lu, pivots, _ = lapack.dgbtrf(band.copy(order="F"), kl, ku, overwrite_ab=1)
        norm = norm_1(matrix)

        def solve(b, transpose):
            return lapack.dgbtrs(lu, kl, ku, b, pivots, trans=int(transpose))[0]

        t_trs = best_ms(lambda: solve(np.ones(n), False), repeats)
        t_con = best_ms(lambda: lapack.dgbcon(kl, ku, lu, pivots, norm), repeats)
        t_ours = best_ms(lambda: inverse_norm_1(solve, n), repeats)
        rcond, _ = lapack.dgbcon(kl, ku, lu, pivots, norm)
        ours = norm * inverse_norm_1(solve, n)
    print(
        f"{label:<24} {n:>6} {kl:>4} | {t_trf:>9.2f} {t_trs:>9.2f} {t_con:>9.2f} {t_ours:>8.2f} "
        f"{t_con / t_ours:>10.2f} "
        f"| {1 / rcond:>12.6g} {ours:>12.6g}",
        flush=True,
    )
    name = f"condition {label}, {n} unknowns: gbcon / ours"
    plain = n * (2 * kl + ku) > PLAIN_SOLVE_WORK
    report.figure(name, t_con / t_ours, "x", "the solve uses ours" if plain else "the solve uses gbcon")
    report.target(
        name, ">=" if plain else "<=", 1.0, f"the estimate on plain solves above {PLAIN_SOLVE_WORK:.0e} multiply-adds"
    )
    report.figure(f"condition {label}, {n} unknowns: relative difference", abs(ours * rcond - 1), "")


def auto(report: Report, label, d) -> None:
    A, fields = d.matrix, d.basis.fields
    n = A.shape[0]
    widths = band_widths(A, unknown_order(d.band_order, fields))
    per_entry = widths.work / A.nnz
    repeats = 1 if report.quick else 3 if n < 20_000 else 1
    times = {"direct": [], "amg": []}
    results = {}
    for _ in range(repeats):  # alternated: both see the machine as it is then
        for solver in times:
            start = time.perf_counter()
            results[solver] = solve_linear(
                A, d.rhs, solver, tol=AUTO_KRYLOV_TOLERANCE, fields=fields, family=d.family, band_order=d.band_order
            )
            times[solver].append(time.perf_counter() - start)
    direct, amg = min(times["direct"]), min(times["amg"])
    exact = results["direct"].values
    difference = np.linalg.norm(results["amg"].values - exact) / np.linalg.norm(exact)
    order = max(d.scene.field_orders)
    picks = "amg" if auto_takes_krylov(widths, fields, d.family, order) else results["direct"].solver
    name = f"auto {label}, {n} unknowns: direct / amg"
    report.figure(name, direct / amg, "x", f"band work {per_entry:.0f} per entry; auto picks {picks}")
    if picks == "amg":
        report.target(name, ">=", 1.0, "auto takes AMG where it is the faster")
    print(
        f"{label:<24} {n:>8} {A.nnz / n:>7.1f} {widths.kl:>5} {per_entry:>9.0f} {widths.work:>9.2e} | "
        f"{1e3 * direct:>9.1f} {1e3 * amg:>8.1f} {direct / amg:>6.2f} | {results['amg'].iterations:>4} "
        f"{difference:>8.1e} | {picks}",
        flush=True,
    )


HEADS = {
    "pick": (
        f"band limit {BAND_LIMIT_BYTES / 2**20:.0f} MiB, least band density {BAND_MIN_DENSITY}; per row: entries a row "
        "and field\n"
        f"{'case':<22} {'unknowns':>8} {'per row':>7} {'kl':>5} {'band MiB':>8} | {'banded ms':>10} {'superlu ms':>10} "
        f"{'ratio':>6} | {'res band':>8} {'res slu':>8} | direct picks"
    ),
    "ordering": (
        f"{'case':<22} {'unknowns':>8} {'nnz':>9} | {'COLAMD ms':>9} {'fill':>5} {'residual':>8} | "
        f"{'MMD ms':>9} {'fill':>5} {'residual':>8} | speed-up"
    ),
    "superlu-mode": (
        f"{'case':<26} {'unknowns':>8} | {'default ms':>10} {'fill':>5} {'residual':>8} | "
        f"{'symmetric ms':>12} {'fill':>5} {'residual':>8} | {'ratio':>5}"
    ),
    "band-order": (
        f"{'case':<18} {'unknowns':>8} | {'RCM kl':>6} {'grid kl':>7} | {'RCM ms':>8} {'grid ms':>8} {'RCM/grid':>8}"
    ),
    "condition": (
        f"{'case':<24} {'n':>6} {'kl':>4} | {'gbtrf ms':>9} {'gbtrs ms':>9} {'gbcon ms':>9} {'ours ms':>8} "
        f"{'gbcon/ours':>10} | {'cond (gbcon)':>12} {'cond (ours)':>12}"
    ),
    "auto": (
        f"{'case':<24} {'unknowns':>8} {'nnz/row':>7} {'kl':>5} {'work/nnz':>9} {'work':>9} | "
        f"{'direct ms':>9} {'amg ms':>8} {'ratio':>6} | {'its':>4} {'rel diff':>8} | auto picks"
    ),
}
STUDIES = {
    "pick": pick,
    "ordering": ordering,
    "superlu-mode": superlu_mode,
    "band-order": band_order,
    "condition": condition,
    "auto": auto,
}


def run(report: Report, *, study: str = "all") -> None:
    if study != "all" and study not in STUDIES:
        raise ValueError(f"study must be all or one of {list(STUDIES)}, got {study!r}")
    for name in STUDIES if study == "all" else (study,):
        print(f"\n## {name}\n")
        print(HEADS[name])
        with threads.serial_blas():  # BLAS on one thread, as inside ``solve`` (large banded LUs take both)
            for label, size, options in CASES[name]:
                if report.quick and size >= QUICK_UNKNOWNS:
                    continue
                scene, solve_options, nodes = door_arguments(options())
                STUDIES[name](report, label, discretise(scene, solve_options, nodes=nodes))
