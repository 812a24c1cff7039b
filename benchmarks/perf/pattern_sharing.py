"""Shared local operators (the default) against fitting every node at its own offsets, and
mirror-image patterns sharing one fit against each fitted itself.

Nodes whose scaled neighbour offsets agree to 2^-40 share one operator. Where coordinates carry
rounding (a spacing that is not a binary fraction), the members of a pattern differ by about
eps |x| / h; this prints the L2 error and the solve time of both variants side by side
(``share_patterns=False`` fits every node alone), and the memory the shared operators take.

The mirror table: distinct patterns that are images of each other under a signed permutation of
the axes that leaves the basis unchanged share one least-squares fit (``runtime/symmetry.py``;
``share_mirrors=False`` fits each distinct pattern). For DTM-IV on poisson2d and poisson3d grids,
side by side in one process (alternated rounds, best of ``rounds``): the distinct patterns, the
patterns factored with and without the sharing, the local work (kernel and local solves) and the
L2 errors; and the whole solves of fem_compare's fastest configurations to 1e-4 % and 1e-6 %.

    .venv/bin/python benchmarks/run.py pattern_sharing [--set rounds=5]
"""

from __future__ import annotations

import contextlib

import numpy as np

from benchmarks.suite import Report
from dtmgen import SolveOptions
from dtmgen.runtime import discretise, solve
from dtmgen.runtime.methods import least_squares
from dtmgen.runtime.solver import prepare

QUICK = "the three smallest cases; the memory table at 10^4 nodes; the mirror table at 629 and about 10^3 nodes"

CASES = (
    ("bvp1d", {"method": "dtm3", "order": 8, "nodes": 1000}),
    ("bvp1d", {"method": "dtm3", "order": 6, "nodes": 100}),
    ("bvp1d", {"method": "dtm4", "order": 8, "nodes": 1000}),
    ("poisson2d", {"method": "dtm4", "order": 8, "spacing": 0.25, "rho": 5.0}),
    ("poisson2d", {"method": "dtm4", "order": 8, "spacing": 0.0625, "rho": 5.0}),
    ("poisson2d", {"method": "dtm3", "order": 8, "spacing": 0.125}),
    ("poisson2d", {"method": "ssph", "order": 4, "spacing": 0.0625, "rho": 5.0}),
    ("poisson2d", {"method": "dtm4", "order": 4, "nodes": 100_000, "rho": 3.0}),
)


MIRROR_CASES = (
    ("poisson2d", {"method": "dtm4", "order": 6, "spacing": 0.25, "rho": 5.0}),
    ("poisson2d", {"method": "dtm4", "order": 4, "nodes": 100_000}),
    ("poisson3d", {"method": "dtm4", "order": 2, "nodes": 27_000}),
    ("poisson3d", {"method": "dtm4", "order": 4, "nodes": 27_000}),
)


#: fem_compare's fastest configurations to 1e-4 % and 1e-6 % (poisson2d, 629 nodes): whole solves.
MIRROR_SOLVES = (
    {"method": "dtm4", "order": 6, "spacing": 0.25, "kernel": "rsgf", "rho": 5.0},
    {"method": "dtm4", "order": 8, "spacing": 0.25, "kernel": "rsgf", "rho": 5.0},
)


@contextlib.contextmanager
def _counted():
    """Counts the patterns the least-squares fits factor while it is open (``[total]``)."""
    count = [0]
    fit = least_squares.least_squares_patterns

    def counted(patterns, **kwargs):
        count[0] += patterns.count
        return fit(patterns, **kwargs)

    least_squares.least_squares_patterns = counted
    try:
        yield count
    finally:
        least_squares.least_squares_patterns = fit


def mirrors(report: Report, rounds: int) -> None:
    """The mirror table (module docstring)."""
    print(
        f"{'case':<48}{'nodes':>8}{'patterns':>9}{'fitted':>8}{'alone':>7}"
        f"{'local ms':>10}{'alone ms':>10}{'ratio':>7}{'L2 %':>11}{'alone L2 %':>11}"
    )
    cases = MIRROR_CASES
    if report.quick:
        cases = (MIRROR_CASES[0], (MIRROR_CASES[1][0], dict(MIRROR_CASES[1][1], nodes=10_000)))
        cases += tuple((scene, dict(options, nodes=1_000)) for scene, options in MIRROR_CASES[2:])
    for scene, options in cases:
        setups = {shared: prepare(scene, SolveOptions(share_mirrors=shared, **options)) for shared in (True, False)}
        best, fitted = {True: np.inf, False: np.inf}, {}
        for r in range(rounds + 1):  # the first round warms the caches
            for shared in (True, False) if r % 2 else (False, True):
                with _counted() as count:
                    d = discretise(setups[shared].scene, setup=setups[shared])
                fitted[shared] = count[0]
                if r:
                    best[shared] = min(best[shared], d.timings["kernel"] + d.timings["local_solve"])
        errors = {
            shared: solve(setups[shared].scene, setup=setups[shared]).l2_error_percent for shared in (True, False)
        }
        label = f"{scene} " + " ".join(f"{k}={v}" for k, v in options.items())
        nodes, patterns = d.nodes.count, len(d.fits.patterns)
        ratio = best[False] / best[True]
        print(
            f"{label:<48}{nodes:>8}{patterns:>9}{fitted[True]:>8}{fitted[False]:>7}{1e3 * best[True]:>10.2f}"
            f"{1e3 * best[False]:>10.2f}{ratio:>7.2f}{errors[True]:>11.4g}{errors[False]:>11.4g}",
            flush=True,
        )
        note = f"{nodes} nodes, {patterns} distinct patterns, best of {rounds}"
        report.figure(f"mirrors, {label}: patterns fitted, shared", fitted[True], "", note)
        report.figure(f"mirrors, {label}: patterns fitted, alone", fitted[False], "", note)
        report.figure(f"mirrors, {label}: local work, shared", 1e3 * best[True], "ms", note)
        report.figure(f"mirrors, {label}: local work, alone", 1e3 * best[False], "ms", note)
        report.figure(f"mirrors, {label}: alone / shared local work", ratio, "x", note)
        report.figure(f"mirrors, {label}: L2 error, shared", errors[True], "%")
        report.figure(f"mirrors, {label}: L2 error, alone", errors[False], "%")


def mirror_solves(report: Report, rounds: int) -> None:
    """fem_compare's fastest configurations, whole solves (less scene loading and code generation,
    as fem_compare times them) with and without the mirror sharing, alternated, best of ``rounds``."""
    print(f"\n{'poisson2d whole solve':<48}{'shared ms':>10}{'alone ms':>10}{'ratio':>7}{'L2 %':>11}{'alone L2 %':>11}")
    for options in MIRROR_SOLVES:
        best, errors = {True: np.inf, False: np.inf}, {}
        for r in range(rounds + 1):
            for shared in (True, False) if r % 2 else (False, True):
                result = solve("poisson2d", SolveOptions(share_mirrors=shared, **options))
                errors[shared] = result.l2_error_percent
                if r:
                    t = result.timings
                    best[shared] = min(best[shared], t["total"] - t["generate"] - t["scene"])
        label = " ".join(f"{k}={v}" for k, v in options.items())
        ratio = best[False] / best[True]
        print(
            f"{label:<48}{1e3 * best[True]:>10.2f}{1e3 * best[False]:>10.2f}{ratio:>7.2f}"
            f"{errors[True]:>11.4g}{errors[False]:>11.4g}",
            flush=True,
        )
        report.figure(f"mirrors, poisson2d {label}: whole solve, shared", 1e3 * best[True], "ms", f"best of {rounds}")
        report.figure(f"mirrors, poisson2d {label}: whole solve, alone", 1e3 * best[False], "ms", f"best of {rounds}")
        report.figure(f"mirrors, poisson2d {label}: alone / shared whole solve", ratio, "x")


def run(report: Report, *, rounds: int = 5) -> None:
    """``rounds``: the mirror tables' alternated rounds, best of them."""
    mirrors(report, 1 if report.quick else rounds)
    mirror_solves(report, 1 if report.quick else rounds)
    print()
    quick = report.quick
    print(f"{'case':<62} {'shared L2 %':>12} {'per node L2 %':>14} {'shared s':>9} {'per node s':>11}")
    for scene, kwargs in (CASES[1], CASES[3], CASES[5]) if quick else CASES:
        solve(scene, SolveOptions(**kwargs))  # module and kernel derivatives cached
        shared = solve(scene, SolveOptions(**kwargs))
        alone = solve(scene, SolveOptions(share_patterns=False, **kwargs))
        label = f"{scene} " + " ".join(f"{k}={v}" for k, v in kwargs.items())
        print(
            f"{label:<62} {shared.l2_error_percent:>12.4g} {alone.l2_error_percent:>14.4g} "
            f"{shared.timings['total']:>9.3f} {alone.timings['total']:>11.3f}"
        )
        report.figure(f"{label}: L2 error, shared", shared.l2_error_percent, "%")
        report.figure(f"{label}: L2 error, per node", alone.l2_error_percent, "%")
        report.figure(f"{label}: per node / shared, seconds", alone.timings["total"] / shared.timings["total"], "x")

    print()
    print(f"{'poisson2d dtm4 p=2, rho 3':<28} {'nodes':>8} {'operators':>9} {'stored MB':>10} {'per node MB':>12}")
    for nodes in (10_000,) if quick else (10_000, 100_000, 1_000_000):
        d = discretise("poisson2d", SolveOptions(method="dtm4", order=2, rho=3.0, nodes=nodes))
        per_node = d.fits.patterns[0].nbytes * d.nodes.count / 1e6
        stored = d.fits.patterns.nbytes / 1e6
        print(f"{'':<28} {d.nodes.count:>8} {len(d.fits.patterns):>9} {stored:>10.2f} {per_node:>12.0f}")
        report.figure(f"poisson2d dtm4 p=2 rho 3, {d.nodes.count} nodes: operators", len(d.fits.patterns), "")
        report.figure(f"poisson2d dtm4 p=2 rho 3, {d.nodes.count} nodes: stored", stored, "MB")
        report.figure(f"poisson2d dtm4 p=2 rho 3, {d.nodes.count} nodes: one per node", per_node, "MB")
