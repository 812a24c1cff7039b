"""The memory a solve needs, estimated before the node set is made, and refused when the machine
cannot give it.

A node set of ``N`` nodes with ``m`` neighbours each (the lattice points within the support's
radius, at most ``N``), ``F`` fields and ``k`` local unknowns holds, stage after stage, at least

* throughout: the nodes (coordinates, normals, parts: ``N (16 d + 8)`` bytes) and the supports (an
  index and a mask per neighbour, ``9 N m``);
* in the neighbour search: the supports once more as they are built (a grid's stencil), or the
  KD-tree's pairs (``16 N m``);
* in the local fits: the fits' operators, ``8 u k m F`` for ``u`` distinct neighbour patterns (on a
  box's uniform grid the nodes at the same clipped distances from the faces share one,
  ``u = prod_i min(n_i, 2 r + 1)`` for ``r`` the support's reach in grid steps; on jittered nodes
  every node has its own), and each block's offsets, quantised pattern keys and masks,
  ``(32 d + 16)`` bytes per node and neighbour of a block of 20 000 nodes, one block per thread;
* in the global system: the operators, ``N F`` rows of ``m F`` entries with a value and a column
  each (12 bytes, 16 from 2^31 entries), twice (the matrix and at least as much again for its
  solver: an LU's fill, an AMG hierarchy, Krylov vectors), and the fitted coefficients
  (``16 N F n_e``); the supports too, but in a solve (not its error estimate's reference solves)
  on a tensor grid of :data:`RELEASE_SUPPORTS_FROM` nodes or more, which lets go of them for its
  global solve (:func:`supports_released`).

The largest stage is the need. Each term is a lower bound of what the stage allocates (measured:
the traced peaks of 22 solves from 729 to 2 x 10^5 nodes in 1D to 3D are 1.01 to 3.4 times the
estimate, tests/test_memory_estimate.py), so it refuses only runs that cannot fit: ``--nodes
100000000`` (206 GiB), poisson3d at spacing 0.004 (37 GiB), a kernel whose shape parameter makes
every node every other's neighbour (``--shape-d 1000000``: ``m = N``), before any array is made,
not after minutes of work or in the allocator. The need is the largest of the solve's and, where
the result carries an error estimate, of its two reference solves (orders ``p + 1`` and ``p + 2``,
their fits, operators and rows counted on the ball that holds as many neighbours as their nearest
supports keep, and their default supports searched and held, except on a box's tensor grid without
fictitious nodes, whose nearest supports are built from the stencil; with ``estimate_support="default"`` on the default
supports whole). The
available memory is the kernel's ``MemAvailable`` (``/proc/meminfo``), at most the room under a
control group's limit, else ``os.sysconf``'s available pages; where none can be read, nothing is
refused.
"""

from __future__ import annotations

import math
import os
import time
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..options import OptionError

GIB = 2.0**30


class MemoryNeedError(OptionError):
    """A solve whose estimated memory exceeds what the machine has available (exit status 2: the
    options that set its size are what to change)."""


@dataclass(frozen=True)
class MemoryNeed:
    """The estimate: ``bytes`` in all, its ``parts``, and the configuration it is for."""

    bytes: float
    parts: dict
    nodes: int
    neighbours: int
    order: int
    unknowns: int

    def describe(self, reference: bool = False) -> str:
        """The need in words; ``reference``: it is an error estimate's reference solve's."""
        sizes = {k: v for k, v in self.parts.items() if k != "stage" and v >= 0.01 * GIB}
        parts = ", ".join(f"{name} {size / GIB:.3g}" for name, size in sizes.items())
        stage = f" in its {self.parts['stage']}" if "stage" in self.parts else ""
        which = " (its error estimate's reference solve)" if reference else ""
        return (
            f"about {self.bytes / GIB:.3g} GiB{stage} for {self.nodes:.4g} nodes with {self.neighbours:.4g} "
            f"neighbours each at order {self.order}{which} ({self.unknowns} local unknowns"
            f"{'; GiB: ' + parts if parts else ''})"
        )


def available_memory() -> float | None:
    """Bytes this process can still allocate without swapping: ``MemAvailable``, at most the control
    group's limit less its usage (cgroup v2, then v1), else ``os.sysconf``'s available pages; None
    where none can be read."""
    available = _meminfo_available()
    if available is None:
        try:
            available = float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (AttributeError, OSError, ValueError):
            available = None
    limit = _cgroup_room()
    if limit is not None:
        available = limit if available is None else min(available, limit)
    return available


def _meminfo_available() -> float | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return float(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def _cgroup_room() -> float | None:
    """The room left under this process's control group memory limit, or None without a limit."""
    pairs = (
        ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
        ("/sys/fs/cgroup/memory/memory.limit_in_bytes", "/sys/fs/cgroup/memory/memory.usage_in_bytes"),
    )
    for limit_path, usage_path in pairs:
        try:
            text = Path(limit_path).read_text().strip()
            if text == "max":
                return None
            limit = float(text)
            if limit >= 2.0**60:  # cgroup v1's "no limit"
                return None
            usage = float(Path(usage_path).read_text().strip())
            return max(0.0, limit - usage)
        except (OSError, ValueError):
            continue
    return None


def neighbours_within(radius: float, steps: np.ndarray) -> int:
    """Lattice points within ``radius`` of a lattice point of steps ``steps`` (the point itself
    included): counted for up to 10^6 candidates, else the ball's volume over the cell's (counted
    once per radius and steps in a process: every solve checks its memory, :func:`check_solve_memory`)."""
    return _neighbours_within(float(radius), tuple(float(s) for s in np.asarray(steps, dtype=float)))


@lru_cache(maxsize=256)
def _neighbours_within(radius: float, steps: tuple[float, ...]) -> int:
    steps = np.asarray(steps)
    reach = np.floor(radius / steps * (1 + 1e-9)).astype(np.int64)
    if float(np.prod(2.0 * reach + 1)) <= 1e6:
        axes = [np.arange(-r, r + 1) * s for r, s in zip(reach, steps, strict=True)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(steps))
        return int(np.sum(np.einsum("nd,nd->n", grid, grid) <= (radius * (1 + 1e-9)) ** 2))
    d = len(steps)
    ball = math.pi ** (d / 2) / math.gamma(d / 2 + 1) * radius**d
    return int(ball / float(np.prod(steps)))


def nearest_radius(radius: float, steps: np.ndarray, keep: int) -> float:
    """The smallest radius up to ``radius`` whose ball around a lattice point of ``steps`` holds
    ``keep`` lattice points (the point itself included), or ``radius`` where none does."""
    steps = tuple(float(s) for s in np.asarray(steps, dtype=float))  # once, not at each of the 40 counts
    radius = float(radius)
    if _neighbours_within(radius, steps) <= keep:
        return radius
    low, high = 0.0, radius
    for _ in range(40):  # bisection on the count, which grows with the radius
        middle = (low + high) / 2
        if _neighbours_within(middle, steps) >= keep:
            high = middle
        else:
            low = middle
    return high


def solve_need(
    counts: tuple[int, ...],
    lengths: np.ndarray,
    fraction: float,
    radius: float,
    fields: int,
    unknowns: int,
    exponents: int,
    order: int,
    shared: bool,
    releases: bool = False,
    kept_radius: float | None = None,
) -> MemoryNeed:
    """The lower bound of the module docstring for one solve: a grid of ``counts`` per axis over a
    box of ``lengths`` of which ``fraction`` lies in the domain, a support of ``radius`` (units of
    the coordinates), ``fields``, local ``unknowns`` and ``exponents`` (``n_e``); ``shared``: the
    nodes form a tensor grid, which shares neighbour patterns and takes its supports from a stencil
    (no jitter, no curved part); ``releases``: the solve lets go of its supports for its global
    solve on such a grid of :data:`RELEASE_SUPPORTS_FROM` nodes or more (a solve's own, not its
    error estimate's reference solves); ``kept_radius``: the supports are searched and held at
    ``radius`` but the fits, operators and rows use the neighbours within this one (the error
    estimate's nearest supports, cut from the default ones). The stages hold their arrays one after
    the other: the largest stage is the need."""
    from .local import CHUNK
    from .threads import HELPERS

    counts_ = np.asarray(counts, dtype=float)
    steps = lengths / np.maximum(counts_ - 1, 1)
    d = len(counts)
    N = float(np.prod(counts_)) * fraction
    m = min(float(neighbours_within(radius, steps)), N)  # searched and held
    kept = m if kept_radius is None else min(float(neighbours_within(kept_radius, steps)), m)  # fitted
    reach = np.floor((radius if kept_radius is None else kept_radius) / steps)
    patterns = min(float(np.prod(np.minimum(counts_, 2 * reach + 1))), N) if shared else N
    entries = N * fields * kept * fields
    per_entry = 12.0 if entries < 2**31 else 16.0
    block = min(N, CHUNK)
    parallel = min(HELPERS + 1, max(1.0, math.ceil(N / CHUNK)))
    nodes = N * (16 * d + 8)
    supports = 9 * N * m
    operators = 8 * patterns * unknowns * kept * fields
    held = 0.0 if releases and shared and N >= RELEASE_SUPPORTS_FROM else supports  # through the global solve
    stages = {
        # the supports, and the pairs of a KD-tree search (a grid's stencil builds them in place)
        "neighbour search": nodes + supports + (9 if shared else 16) * N * m,
        # each block's offsets, quantised pattern keys and masks per neighbour, blocks over the threads;
        # a tensor grid finds its patterns from the index differences (8 bytes a node and neighbour)
        # and forms offsets and kernel values for its patterns only
        "local fits": nodes + supports + operators + parallel * block * kept * (32 * d + 16)
        if not shared
        else nodes + supports + operators + parallel * kept * (8 * block + (8 * d + 8) * min(block, patterns)),
        # the matrix and at least as much again for its solver (an LU's fill, AMG, Krylov vectors)
        "global system": nodes
        + held
        + operators
        + 2 * (entries * per_entry + 8 * N * fields)
        + 16 * N * fields * exponents,
    }
    stage = max(stages, key=stages.get)
    parts = {"stage": stage, "nodes": nodes, "supports": supports, "operators": operators}
    if stage == "local fits":
        parts["fit blocks' temporaries"] = stages[stage] - nodes - supports - operators
    elif stage == "global system":
        parts["supports"] = held
        parts["global system and its solver"] = stages[stage] - nodes - held - operators
    else:
        parts["search pairs"] = stages[stage] - nodes - supports
    return MemoryNeed(stages[stage], parts, int(N), int(m), order, unknowns)


def check_memory(need: MemoryNeed, advice: str, available: float | None = None, reference: bool = False) -> None:
    """Refuse ``need`` where it exceeds the available memory (:func:`available_memory`)."""
    available = available_memory() if available is None else available
    if available is None or need.bytes <= available:
        return
    raise MemoryNeedError(
        f"this solve needs {need.describe(reference)}, but the machine has {available / GIB:.3g} GiB available; "
        f"{advice}"
    )


def estimate_solve(scene, options, module) -> list[MemoryNeed]:
    """The needs of ``dtmgen.solve(scene, options)`` with ``module`` generated for it: the solve's,
    then (``options.estimate``) its reference solves' (orders ``p + 1`` and ``p + 2``, DTM-IV,
    default supports); empty where the node set is not a grid made from the options."""
    from math import comb

    from ..expansion.limits import MAX_ORDER
    from ..scene.domains import Box
    from .fictitious import fictitious_layers
    from .kernels import KERNELS
    from .nodes import grid_counts
    from .support import REFERENCE_NEIGHBOURS_PER_UNKNOWN, default_support, local_unknowns, module_unknowns

    if options.spacing is None and options.nodes is None:
        return []
    try:
        counts = grid_counts(scene, spacing=options.spacing, nodes=options.nodes)
    except Exception:  # a grid the node generation refuses itself, with its own message
        return []
    domain = scene.domain
    lows = np.array([float(a) for a, _ in domain.bounds])
    lengths = np.array([float(b) for _, b in domain.bounds]) - lows
    curved = any(not domain.is_planar(p) for p in domain.parts)
    fraction = 1.0
    if curved:  # the share of the bounding box inside the domain, from a 17^d grid
        axes = [np.linspace(lo, lo + length, 17) for lo, length in zip(lows, lengths, strict=True)]
        grid = np.stack([a.ravel() for a in np.meshgrid(*axes, indexing="ij")], axis=-1)
        fraction = max(float(np.mean(domain.contains(grid, 0.0))), 1.0 / len(grid))
    spacing = float(np.min(lengths / np.maximum(np.asarray(counts, dtype=float) - 1, 1)))
    fields, dim = len(scene.field_names), scene.dimension
    shared = not options.jitter and not curved
    # the nodes are a Lattice (runtime/nodes/grid.py): a box's grid without fictitious nodes
    lattice = shared and isinstance(domain, Box) and fictitious_layers(scene) == 0

    def need(
        order: int, unknowns: int, exponents: int, rho, h_factor, releases: bool = False, nearest: bool = False
    ) -> MemoryNeed:
        if options.kernel in KERNELS:
            rho, h_factor = default_support(options.kernel, dim, unknowns, fields, rho, h_factor)
            radius = KERNELS[options.kernel].radius(rho) * h_factor * spacing
        else:  # a kernel whose radius dtmgen does not know: nothing estimated
            return MemoryNeed(0.0, {}, 0, 0, order, unknowns)
        kept = None
        if nearest:  # the reference's nearest supports, cut from the default ones it searches and holds
            steps = lengths / np.maximum(np.asarray(counts, dtype=float) - 1, 1)
            keep = math.ceil(REFERENCE_NEIGHBOURS_PER_UNKNOWN * unknowns / fields)
            kept = nearest_radius(radius, steps, keep)
            if lattice:  # a box's tensor grid: built from the stencil at the kept radius, nothing wider held
                radius, kept = kept, None
        return solve_need(counts, lengths, fraction, radius, fields, unknowns, exponents, order, shared, releases, kept)

    unknowns = module_unknowns(module)
    needs = [need(options.order, unknowns, len(module.EXPONENTS), options.rho, options.h_factor, releases=True)]
    if options.estimate:
        for higher in (options.order + 1, options.order + 2):
            if higher <= MAX_ORDER:
                reference = local_unknowns(scene, higher, None, "dtm")
                nearest = options.estimate_support == "nearest"
                needs.append(need(higher, reference, comb(higher + dim, dim), None, None, nearest=nearest))
    return needs


#: A solve estimated to need less than this is not checked against the memory the system reports.
UNCHECKED_BYTES = 64 * 2**20


def check_solve_memory(scene, options, module, available: float | None = None) -> None:
    """Refuse a solve whose estimated need (:func:`estimate_solve`, the largest of the solve's
    and its estimate's) exceeds the available memory, saying what to change."""
    needs = estimate_solve(scene, options, module)
    if not needs:
        return
    largest = max(needs, key=lambda n: n.bytes)
    if available is None and largest.bytes < UNCHECKED_BYTES:
        return  # no machine that runs Python lacks this: the system's counters are not read
    available = available_memory() if available is None else available
    if available is None or largest.bytes <= available:
        return
    advice = "use a coarser --spacing (or fewer --nodes), a smaller support (--rho, --shape-d) or a lower order"
    if needs[0].bytes <= available:  # the solve fits, its error estimate's reference does not
        advice = (
            f"the solve itself needs {needs[0].bytes / GIB:.3g} GiB, its error estimate's reference solve at order "
            f"{largest.order} the rest: --no-estimate skips the estimate, or {advice}"
        )
    check_memory(largest, advice, available, reference=largest is not needs[0])


# -- what a large solve lets go of during its global solve ---------------------------------------
#: From this many nodes a solve on a tensor grid lets go of its supports (the ``(N, m)`` neighbour
#: index and mask: 224 MiB of the 1.07 GiB a 10^6-node poisson2d solve at dtm3 order 2 holds
#: before its global solve) while it solves the global system, whose AMG setup is the peak of the
#: solve's memory, and finds them again from the grid's stencil after it (0.2-0.5 s at 10^6 nodes,
#: about 5 % of the solve): the fitted coefficients, ``result.at`` and the error estimate's reuse
#: read them afterwards. Scattered nodes keep theirs (a KD-tree search again would cost 6 s at 10^6
#: nodes); so do smaller solves, where the search again would cost more than the memory is worth.
#: benchmarks/perf/perf_amg.py.
RELEASE_SUPPORTS_FROM = 200_000


def releases_supports(nodes, neighbours, ratio) -> bool:
    """Whether a solve on ``nodes`` lets go of its ``neighbours`` during its global solve
    (:data:`RELEASE_SUPPORTS_FROM`): a tensor grid (its stencil gives the supports again), one
    spacing (no per-node radius), at or above the node count."""
    return (
        neighbours is not None and ratio is None and nodes.lattice is not None and nodes.count >= RELEASE_SUPPORTS_FROM
    )


@contextmanager
def supports_released(setup, discretisation):
    """Within the block, neither ``setup`` nor ``discretisation`` holds the supports (nor the fits
    their index) where :func:`releases_supports` says so; after it, both hold them again, found
    anew from the grid's stencil (the same arrays' values: the search is deterministic), their
    seconds added to the ``neighbours`` timing. Otherwise nothing changes."""
    from dataclasses import replace

    from .neighbours import find_neighbours

    d = discretisation
    if setup.neighbours is not d.neighbours or not releases_supports(d.nodes, d.neighbours, setup.ratio):
        yield
        return
    radius = d.neighbours.radius
    setup.neighbours = d.neighbours = None
    d.fits = replace(d.fits, index=None)
    try:
        yield
    finally:
        tick = time.perf_counter()
        found = find_neighbours(d.nodes.points, radius, d.nodes.lattice)
        setup.neighbours = d.neighbours = found
        d.fits = replace(d.fits, index=found.index)
        d.timings["neighbours"] = d.timings.get("neighbours", 0.0) + time.perf_counter() - tick
