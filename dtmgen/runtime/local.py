"""Local fits of all nodes, batched: the blocks, the shared patterns and the threads; the fit of
each method is its own module (:mod:`dtmgen.runtime.methods`).

Each node ``i`` fits its local expansion (the generated module's basis, in offsets scaled by
the smoothing length, ``X = (x_j - x_i) / h``) to the nodal values of its neighbours. Every
method yields, per node, ``a_i = H_i T_nbr + o_i``: the free coefficients as a linear map of
the neighbours' nodal values plus a known offset (from the source terms built into the basis).
Nodes whose neighbours sit at the same scaled offsets share one operator, so a block's fit is
done once per distinct neighbour pattern (:class:`~dtmgen.runtime.methods.PatternBlock`).

* ``ssph`` (Eq. 3.5-3.10, :mod:`~dtmgen.runtime.methods.ssph`) and ``dtm4`` (the "fourth
  approach" of §4.3.3, :mod:`~dtmgen.runtime.methods.dtm4`): weighted least squares,
  ``min sum_j W_j |T_j - P_j a|^2``, on the full and on the reduced basis.
* ``dtm3`` (Eq. 4.39, 4.44, :mod:`~dtmgen.runtime.methods.dtm3`): test functions ``D^b W``
  paired with the free coefficients ``b``.
* ``dtm2`` (Eq. 4.23-4.35, :mod:`~dtmgen.runtime.methods.dtm2`): the fit equation (4.22)
  differentiated, its data derivatives from the neighbours' DTM-III fits (a two-hop coupling).
* ``dtm1`` (Eq. 4.14-4.21, :mod:`~dtmgen.runtime.methods.dtm1`): the basis derivatives
  weighted by W against the data's derivatives moved onto the kernel by parts.

See docs/methods.md for the reading of each formulation.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sps

from ..options import LOCAL_SOLVES, METHODS  # noqa: F401  (re-exported)
from . import varying
from .coupling import Coupling, apply_patterns, sparse_from_dense
from .distinct import QUANTUM, distinct_rows
from .kernels import Kernel
from .local_algebra import (  # noqa: F401  (LocalSystemError and INVERSE_CONDITION re-exported)
    INVERSE_CONDITION,
    LocalSystemError,
    pattern_batches,
)
from .methods import BlockFit, BlockNodes, LocalMethod, PatternBlock, method_named
from .methods.base import ScaledKernel, kernel_radius
from .monomials import monomials
from .neighbours import Neighbourhood, support_offsets
from .symmetry import SharedClasses, basis_symmetries, pattern_classes
from .threads import CHUNK, HELPERS, map_blocks


@dataclass(frozen=True)
class ScaledBasis:
    """The module's expansion in offsets scaled by h: ``c~ = R~ a + K~ s`` (scaled coefficients).

    With coordinate-dependent coefficients (a module with ``reduction()``) ``R~`` depends on the
    node: ``reduction`` is ``(N, F, n_e, n_free)`` and the known part is kept already applied to
    each node's sources, ``node_known = K~_i s_i`` ``(N, F, n_e)`` (``known`` is None)."""

    exponents: np.ndarray  # (n_e, dim)
    fields: int
    reduction: np.ndarray  # (F, n_e, n_free), or (N, F, n_e, n_free) per node
    known: np.ndarray | None  # (F, n_e, n_s)
    free: tuple[tuple[int, tuple[int, ...]], ...]  # (field, exponent) of each free coefficient
    unscale: np.ndarray  # (F * n_e,): physical coefficient = scaled / h^degree
    node_known: np.ndarray | None = None  # (N, F, n_e): per-node reductions' known parts

    @property
    def per_node(self) -> bool:
        return self.reduction.ndim == 4

    @property
    def n_free(self) -> int:
        return self.reduction.shape[-1]

    def known_coefficients(self, nodes, sources: np.ndarray | None) -> np.ndarray | None:
        """Scaled known coefficients ``K~ s`` of ``nodes`` ``(n, F, n_e)``, or None without a known part."""
        if self.per_node:
            return None if self.node_known is None else self.node_known[nodes]
        if self.known is None or sources is None:
            return None
        return np.einsum("fes,ns->nfe", self.known, sources[nodes])

    @classmethod
    def from_module(
        cls,
        module,
        h: float,
        points: np.ndarray | None = None,
        sources: np.ndarray | None = None,
        required: np.ndarray | None = None,
    ) -> ScaledBasis:
        """``points`` (and their ``sources``, and which nodes' fits enter the global system) are
        needed for a module whose reduction depends on the node."""
        exps = np.asarray(module.EXPONENTS)
        nf, ne = len(module.FIELDS), len(exps)
        degree = exps.sum(axis=1)
        scale = np.tile(float(h) ** degree, nf)
        if module.FAMILY == "dtm" and hasattr(module, "constraint_rows"):
            from .varying import node_reduction

            if points is None:
                raise ValueError("this module's reduction depends on the node: give the node coordinates")
            red, node_known = node_reduction(module, points, h, sources, required)
            free = tuple((f, tuple(e)) for f, e in module.FREE)
            return cls(exps, nf, red, None, free, 1.0 / scale, node_known)
        if module.FAMILY == "dtm":
            red = np.asarray(module.REDUCTION, dtype=float)
            free = tuple((f, tuple(e)) for f, e in module.FREE)
            free_scale = np.array([float(h) ** sum(e) for _, e in free])
            red = scale[:, None] * red / free_scale[None, :]
            known = getattr(module, "KNOWN", None)
            known = None if known is None else (scale[:, None] * np.asarray(known, dtype=float)).reshape(nf, ne, -1)
        else:
            red = np.eye(nf * ne)
            free = tuple((f, tuple(e)) for f in range(nf) for e in exps)
            known = None
        return cls(exps, nf, red.reshape(nf, ne, -1), known, free, 1.0 / scale)

    def monomials(self, module, offsets: np.ndarray, derivative: tuple[int, ...]) -> np.ndarray:
        """The module's monomials (or a derivative of them) ``(..., n_e)`` at scaled offsets ``(..., dim)``."""
        return monomials(module.EXPONENTS, offsets, derivative)

    def values(self, module, offsets: np.ndarray, derivative: tuple[int, ...]):
        """Basis ``(..., F, n_free)`` and monomials ``(..., n_e)`` at scaled offsets (a node-independent basis)."""
        mono = self.monomials(module, offsets, derivative)
        if len(self.reduction) == 1:  # one field: its basis with a unit field axis, no stacked copy
            return (mono @ self.reduction[0])[..., None, :], mono
        return np.stack([mono @ r for r in self.reduction], axis=-2), mono  # BLAS, per field


@dataclass(frozen=True)
class LocalFits:
    """``a = H T + o`` for all nodes at once, with the local condition numbers.

    ``local[i, k, j, f]`` is the weight of the nodal value ``T[index[i, j], f]`` in free
    coefficient ``k`` of node ``i`` (dense over the padded neighbours: no per-node objects).
    Nodes with the same neighbour pattern have the same operator, so only the distinct ones are
    stored, ``patterns (u, n_free, m, F)``, with each node's ``pattern``: memory ``u n_free m F``
    floats instead of ``N n_free m F`` (10^6 grid nodes at rho = 3: u = 378). DTM-II adds a
    sparse coupling ``extra`` ``(N n_free, N F)`` from its neighbour-derivative estimates, kept
    factored (:class:`Coupling`) because its product reaches the neighbours' neighbours.
    """

    patterns: np.ndarray  # (u, n_free, m, F), or (u, n_t, m, F) right factors with ``left``
    pattern: np.ndarray  # (N,) int: row of ``patterns`` for each node
    index: np.ndarray  # (N, m)
    offset: np.ndarray  # (N, n_free)
    condition: np.ndarray  # (N,)
    extra: Coupling | None = None
    left: np.ndarray | None = None  # (N, n_free, n_t): node-dependent expansions, operator left @ patterns[pattern]

    @property
    def local(self) -> np.ndarray:
        """Every node's operator ``(N, n_free, m, F)`` (materialised: small problems, tests)."""
        if self.left is None:
            return self.patterns[self.pattern]
        u, n_t, m, F = self.patterns.shape
        return (self.left @ self.patterns[self.pattern].reshape(-1, n_t, m * F)).reshape(-1, self.left.shape[1], m, F)

    def row_weights(self, nodes: np.ndarray, on_free: np.ndarray) -> np.ndarray:
        """``on_free[r] . (free coefficients of nodes[r])`` as weights on their neighbours' values
        ``(n, m, F)``, for per-node combinations ``on_free (n, n_free)``."""
        u, n_t, m, F = self.patterns.shape
        if self.left is not None:
            from .varying import per_pattern_product

            lo, hi = (int(nodes[0]), int(nodes[-1]) + 1) if len(nodes) else (0, 0)
            if hi - lo <= 2 * len(nodes) and np.all(np.diff(nodes) > 0):  # increasing and close together: over
                # their range, a view of the left factors, not a gathered copy
                spread = np.zeros((hi - lo, on_free.shape[1]))
                spread[nodes - lo] = on_free
                on_free = np.einsum("nk,nkt->nt", spread, self.left[lo:hi])[nodes - lo]
            else:
                on_free = np.einsum("nk,nkt->nt", on_free, self.left[nodes])
            weights = per_pattern_product(on_free[:, None, :], self.pattern[nodes], self.patterns.reshape(u, n_t, -1))
            return weights.reshape(len(nodes), m, F)
        out = np.empty((len(nodes), m * F))
        for batch in pattern_batches(len(nodes), n_t * m * F):  # the gathered operators, a batch at a time
            local = self.patterns[self.pattern[nodes[batch]]].reshape(-1, n_t, m * F)
            out[batch] = (on_free[batch, None, :] @ local)[:, 0]
        return out.reshape(len(nodes), m, F)

    @property
    def H(self) -> sps.csr_matrix:
        """The whole map as one sparse ``(N n_free, N F)`` matrix (small problems, DTM-II)."""
        H = sparse_from_dense(self.local, self.index, len(self.index))
        return H if self.extra is None else (H + self.extra.matrix).tocsr()

    def apply(self, values: np.ndarray) -> np.ndarray:
        """Free coefficients ``(N, n_free)`` for nodal values ``(N, F)``."""
        out = apply_patterns(self.patterns, self.pattern, self.index, values)
        if self.left is not None:
            out = np.einsum("nkt,nt->nk", self.left, out)
        out += self.offset
        if self.extra is not None:
            out += self.extra.apply(values.ravel()).reshape(out.shape)
        return out


#: The per-node work arrays of one block of fits (monomials, basis values, designs and their
#: factors over every neighbour) are kept near this size: a 3D fit at order 6 holds 515 neighbours
#: of 84 monomials and 49 unknowns, so 729 such nodes in one block would take 1 GB, and two cores
#: would get one block between them.
BLOCK_BYTES = 256 * 2**20
#: The fewest nodes a block of fits holds.
MIN_BLOCK = 64


def lattice_block_size(count: int, width: int, step: int, unknowns: int = 0, sources: int = 0) -> int:
    """Nodes per block of a tensor grid's fits whose patterns come from the index differences and
    share their mirror classes' fits (:func:`mirrored_lattice`): there a node's arrays are its
    support's mask and counts (about :data:`LATTICE_SLOT_BYTES` a neighbour) and its known part's
    offsets (``unknowns`` free coefficients from ``sources`` source terms, each pattern's product
    gathered per node), the basis and the factorisations being per pattern, so the blocks are as
    large as those arrays (:data:`BLOCK_BYTES`) and the threads allow (poisson3d at order 4 on
    27 000 nodes: three blocks, 441 patterns among them, 343 distinct). The first block runs
    alone, so the rest are split between the threads. Results do not depend on the blocks there
    (the classes' canonical images are snapped to the lattice and fitted once for all blocks).
    Where the supports carry their classes (``Neighbourhood.classes``) every node is fitted in one
    pass instead, its patterns found and classified once, and these blocks only number the
    operators (:func:`_block_layout`)."""
    per_node = LATTICE_SLOT_BYTES * width + 8 * unknowns * (sources + 1)
    cap = min(CHUNK, max(MIN_BLOCK, BLOCK_BYTES // max(per_node, 1)))
    return int(max(step, min(cap, -(-count // (HELPERS + 2)))))


#: Bytes a block of lattice fits holds per neighbour slot of a node (:func:`lattice_block_size`).
LATTICE_SLOT_BYTES = 32


def mirrored_lattice(problem: FitProblem, settings: FitSettings, fitter: LocalMethod) -> bool:
    """Whether every block of a tensor grid's fits maps its patterns' operators from mirror
    classes shared by all blocks (what :func:`_fit_block` does on a whole lattice with mirror
    sharing, a least-squares method, a node-independent basis and a symmetric basis and kernel)."""
    return (
        problem.whole_lattice
        and settings.share_patterns
        and settings.share_mirrors
        and fitter.least_squares
        and not problem.basis.per_node
        and problem.scale is None
        and basis_symmetries(problem.basis, problem.kernel) is not None
    )


def block_size(width: int, monomials: int, unknowns: int, fields: int) -> int:
    """Nodes per block of fits: :data:`CHUNK`, fewer where a block's per-node arrays (about
    ``width (monomials + 4 fields unknowns)`` doubles a node) would pass :data:`BLOCK_BYTES`."""
    per_node = 8 * width * (monomials + 4 * fields * unknowns)
    return int(min(CHUNK, max(MIN_BLOCK, BLOCK_BYTES // max(per_node, 1))))


class _TimedKernel:
    """A kernel that adds the seconds spent evaluating it to ``timings['kernel']``."""

    def __init__(self, kernel: Kernel, timings: dict):
        self.kernel, self.timings = kernel, timings

    def __call__(self, offsets, derivative=None):
        start = time.perf_counter()
        try:
            return self.kernel(offsets, derivative)
        finally:
            self.timings["kernel"] = self.timings.get("kernel", 0.0) + time.perf_counter() - start


@dataclass(frozen=True)
class FitSettings:
    """How the local fits are made: the options that reach them, taken whole from
    :class:`~dtmgen.options.SolveOptions` (:meth:`of`). ``method`` names the fit (the registry of
    :mod:`dtmgen.runtime.methods`); ``local_solve`` how the least-squares fits are solved;
    ``max_condition`` the largest condition number of a local system that is solved;
    ``share_patterns``: nodes with the same neighbour pattern share one operator;
    ``share_mirrors``: least-squares patterns that are mirror images of each other (signed
    permutations of the axes under which the basis is invariant) share one fit
    (:mod:`~dtmgen.runtime.symmetry`)."""

    method: str = "dtm3"
    local_solve: str = "qr"
    max_condition: float = 1e12
    share_patterns: bool = True
    share_mirrors: bool = True

    def __post_init__(self) -> None:
        method_named(self.method)  # a ValueError naming the choices
        if self.local_solve not in LOCAL_SOLVES:
            raise ValueError(f"unknown local solve {self.local_solve!r}; choose one of {list(LOCAL_SOLVES)}")

    @classmethod
    def of(cls, options) -> FitSettings:
        """The fit settings of a :class:`~dtmgen.options.SolveOptions` (or anything with its fields)."""
        return cls(
            options.method,
            options.local_solve,
            options.max_condition,
            options.share_patterns,
            options.share_mirrors,
        )

    @property
    def fit(self) -> LocalMethod:
        """The method's local fit (:func:`dtmgen.runtime.methods.method_named`)."""
        return method_named(self.method)


@dataclass(frozen=True)
class FitProblem:
    """What the local fits are made of: the generated module and its basis in offsets over ``h``,
    the nodes' coordinates ``points (N, dim)`` and supports, the kernel and smoothing length ``h``,
    the known functions' transforms at each node (``sources (N, n_s)``), which nodes' fits enter the
    global system (``required (N,)``; None: all; the others, e.g. Dirichlet nodes, are fitted for
    post-processing only, so a poor fit there is reported in ``condition`` but not refused), each
    node's spacing over ``h``'s where the spacing varies (``scale (N,)``), and the tensor grid whose
    nodes these are in its order with its stencil's supports (``lattice``)."""

    module: object
    basis: ScaledBasis
    points: np.ndarray
    neighbours: Neighbourhood
    kernel: Kernel
    h: float
    sources: np.ndarray | None = None
    required: np.ndarray | None = None
    scale: np.ndarray | None = None
    lattice: object = None

    @property
    def whole_lattice(self) -> bool:
        """Whether the nodes are all of a tensor grid's, numbered as its lattice."""
        return self.lattice is not None and self.lattice.count == len(self.points)


def local_fits(problem: FitProblem, settings: FitSettings, timings: dict | None = None) -> LocalFits:
    """Local fits of every node of ``problem`` as ``settings`` say (the method's own fit:
    :mod:`dtmgen.runtime.methods`).

    Nodes are fitted in blocks of :data:`CHUNK` (a method whose rows couple neighbouring fits,
    DTM-II, in one block; fewer where :func:`block_size` or, on a grid fitted from mirror classes,
    :func:`lattice_block_size` says; such a grid whose supports carry their classes in one pass,
    its operators numbered as those blocks would number them, :func:`_block_layout`). Nodes whose
    scaled neighbour offsets agree to 2^-40 share one operator (``share_patterns``); off, every
    node is fitted at its own offsets, which differs only at the level of the coordinates' rounding
    (measurable on 1D grids at the round-off floor, docs/methods.md). Where the nodes' spacing
    varies (``problem.scale``, each node's spacing over ``h``'s) a node's kernel is taken at
    offsets over ``scale_i h`` (its support scales with it) and its basis columns are equilibrated
    by ``scale_i^-degree`` for the factorisation, the operators returned in the common scaling by
    ``h`` (:func:`_column_scale`). On a lattice
    (``problem.lattice``) patterns are found from the index differences (:func:`_lattice_patterns`).
    Blocks after the first run over a thread pool. ``timings`` receives the wall seconds of the
    local work split into kernel evaluations (``kernel``: their share of the blocks'
    thread-seconds) and the rest (``local_solve``).
    """
    fitter = settings.fit
    timings = {} if timings is None else timings
    start = time.perf_counter()
    basis, nb = problem.basis, problem.neighbours
    N = len(problem.points)
    if problem.required is None:
        problem = replace(problem, required=np.ones(N, dtype=bool))
    else:
        problem = replace(problem, required=np.asarray(problem.required, dtype=bool))
    step = (
        N
        if fitter.couples_neighbours
        else block_size(nb.index.shape[1], len(basis.exponents), basis.n_free, basis.fields)
    )
    if basis.per_node:  # per-node factorisations: smaller blocks keep their work arrays small and the threads busy
        step = varying.NODE_BLOCK
    n_free = basis.n_free
    patterns = []
    pattern = np.empty(N, dtype=np.int64)
    offset = np.empty((N, n_free))
    condition = np.empty(N)
    found = 0
    starts = range(0, N, step)
    columns = np.ascontiguousarray(problem.points.T)  # coordinates by axis, for the offsets
    left = None  # node-dependent expansions: the per-node left factors, written by the blocks in place
    if basis.per_node and fitter.node_dependent:
        left = np.empty((N, n_free, fitter.left_width(basis, nb.index.shape[1])))
    on_lattice = problem.whole_lattice and lattice_patterns_apply(problem.lattice, nb.radius, problem.h)
    layout = None  # a tensor grid's patterns found and classified once, numbered as blocks of this many nodes
    if on_lattice and mirrored_lattice(problem, settings, fitter):
        sources = 0 if problem.sources is None else problem.sources.shape[1]
        step = lattice_block_size(N, nb.index.shape[1], step, basis.n_free, sources)
        if nb.classes is not None:  # the supports' classes name the patterns: one pass for every node
            layout, step = step, N
        starts = range(0, N, step)
    # a tensor grid's few distinct patterns: each class of mirror images fitted once for all blocks
    table = SharedClasses() if problem.whole_lattice and settings.share_mirrors and len(starts) > 1 else None

    def fit(lo: int, store: np.ndarray | None = None) -> tuple[BlockFit, float, float]:
        """One block, with the seconds its kernel evaluations took and its own seconds (its operators
        written into its rows of ``store`` where given)."""
        block_timings: dict[str, float] = {}
        tick = time.perf_counter()
        centers = slice(lo, min(N, lo + step))  # a view of each per-node array, no copies
        kernel = _TimedKernel(problem.kernel, block_timings)
        out = None if store is None else store[centers]
        block = _fit_block(problem, settings, fitter, centers, kernel, columns, on_lattice, left, out, table, layout)
        return block, block_timings.get("kernel", 0.0), time.perf_counter() - tick

    # The first block runs alone: it derives (SymPy, not thread-safe) and caches every kernel
    # derivative the others need. The rest are independent and numpy releases the GIL in their
    # batched algebra, so they run over a thread pool, merged below in block order (the result is
    # the serial one; the first failing block raises). Where the first block shares no pattern
    # (scattered nodes) the others are unlikely to: they write their operators into their rows of
    # one array for all nodes, which then needs no concatenation (a copy of them all).
    results = [fit(starts[0])]
    store = None
    if len(starts) > 1 and not basis.per_node and len(results[0][0].operators) == min(N, step):
        store = np.empty((N, *results[0][0].operators.shape[1:]))
        store[: min(N, step)] = results[0][0].operators
    results += map_blocks(lambda lo: fit(lo, store), starts[1:])
    # thread-seconds -> wall seconds: the kernel's share of the blocks' time, applied to their wall time
    busy = sum(r[2] for r in results)
    kernel_seconds = sum(r[1] for r in results) * (time.perf_counter() - start) / busy if busy > 0 else 0.0
    one_pass = layout is not None and len(results) == 1  # a grid's one pass: its arrays are the nodes' own
    if one_pass:
        block = results[0][0]
        pattern, offset, condition = block.pattern.astype(np.int64, copy=False), block.offset, block.condition
        found = len(block.operators)
        patterns.append(block.operators)
    for lo, (block, _, _) in zip(starts, [] if one_pass else results, strict=False):
        centers = slice(lo, min(N, lo + step))
        patterns.append(block.operators)
        pattern[centers] = block.pattern + found
        found += len(block.operators)
        offset[centers], condition[centers] = block.offset, block.condition
    if store is not None and found == N:  # every block wrote all its nodes' own operators in place
        patterns = store
    else:
        patterns = np.concatenate(patterns) if len(patterns) > 1 else patterns[0]
    extra, offset = fitter.coupling(basis, nb, problem.sources, offset, pattern, results[-1][0])
    timings["kernel"] = timings.get("kernel", 0.0) + kernel_seconds
    timings["local_solve"] = timings.get("local_solve", 0.0) + (time.perf_counter() - start) - kernel_seconds
    return LocalFits(patterns, pattern, nb.index, offset, condition, extra, left)


def _fit_block(
    problem: FitProblem,
    settings: FitSettings,
    fitter: LocalMethod,
    centers: slice,
    kernel,
    coords: np.ndarray,
    on_lattice: bool,
    left_all: np.ndarray | None,
    out: np.ndarray | None = None,
    table: SharedClasses | None = None,
    layout: int | None = None,
) -> BlockFit:
    """Fits of the nodes ``centers`` (a slice; coordinates by axis, ``coords (dim, N)``): their
    distinct neighbour patterns and the nodes that take them, fitted by the method ``fitter``
    (with a node-dependent basis its per-node left factors written into ``left_all``; the operators
    into ``out``, where given, its rows of the operators of all nodes; the classes of mirror-image
    patterns, on a lattice, fitted once for all blocks through ``table``). With ``layout`` (a
    tensor grid's nodes in one block, their patterns classified once) the operators are numbered
    as blocks of that many nodes would number theirs (:func:`_block_layout`)."""
    nb, basis = problem.neighbours, problem.basis
    scale = None if problem.scale is None else problem.scale[centers]
    share = settings.share_patterns and problem.scale is None
    index = nb.index[centers]
    labels = range(coords.shape[1])[centers]  # global node numbers, for messages
    n = len(index)
    by_index, first, pattern_of = on_lattice and share and scale is None, None, None
    if by_index:  # a tensor grid's stencil supports: the patterns from the index differences, offsets of one node each
        classes = None if nb.classes is None else nb.classes[centers]
        first, pattern_of = _lattice_patterns(index, nb.mask[centers], centers.start, classes)
        if len(first) == n:  # nothing shared: every node in node order, as below
            by_index, first, pattern_of = False, None, None
            share = False
    if by_index:
        members = first
        offsets = support_offsets(coords, index[first], first + centers.start)
    else:
        offsets = support_offsets(coords, index, centers)
        members = slice(None)
    offsets /= problem.h  # (n, m, dim), or (u, m, dim) on a lattice
    mask = nb.mask[centers][members].astype(float)
    counts = None if fitter.least_squares else nb.mask[centers].sum(axis=1)  # least squares: those of weight below
    if scale is not None:  # a varying spacing: each node's kernel in its own units
        if basis.per_node or not fitter.varying_spacing:
            raise LocalSystemError(
                f"{fitter.name} with coordinate-dependent coefficients or DTM-I/II does not take a varying spacing; "
                "give the spacing as a number, or use dtm3, dtm4 or ssph"
            )
        kernel = ScaledKernel(kernel, scale)
    if fitter.least_squares:
        # every kernel vanishes at its support radius: a neighbour there has no weight in a
        # least-squares fit (a grid whose spacing divides rho h has such neighbours), so it does not
        # count; the moment methods keep it (their tests D^b W do not vanish there)
        radius = kernel_radius(kernel)
        reach = (radius * (1 - 1e-9)) ** 2 if scale is None else ((radius * (1 - 1e-9)) * scale[:, None]) ** 2
        inner = np.einsum("nmd,nmd->nm", offsets, offsets) < reach
        counts = (nb.mask[centers][members] & inner).sum(axis=1)
        if by_index:
            counts = counts[pattern_of]
    required = problem.required[centers]
    where = coords[:, centers].T
    # Too few neighbours for the number of unknowns is a clear error before any algebra.
    few = np.flatnonzero((counts * basis.fields < basis.n_free) & required)
    if few.size:
        i = few[0]
        weighted = " with a nonzero weight" if fitter.least_squares else ""
        raise LocalSystemError(
            f"node {labels[i]} at {where[i].tolist()} has {counts[i]} neighbour(s){weighted} for {basis.n_free} local "
            "unknowns; increase rho (or the shape parameter d) or the h factor, or lower the order/terms"
        )
    # Nodes with the same neighbour pattern (scaled offsets equal to 2^-40, e.g. the interior of a
    # uniform grid; neighbours come in a canonical order) share the basis values, the weights and
    # the factorisation: each distinct pattern is evaluated and factored once, and only the
    # source terms (which differ from node to node) are applied per node.
    if not by_index:
        first, pattern_of = _distinct_patterns(offsets, nb.mask[centers]) if share else (None, None)
    gather = pattern_of
    shared = first is not None and len(first) < n
    if not shared:  # nothing shared (scattered nodes): node order, views not gathers
        first = gather = slice(None)
        pattern_of = np.arange(n)
    if by_index:
        off_u, mask_u = offsets, mask  # the patterns' own
    else:
        off_u, mask_u = offsets[first], mask[first]
    # mirror-image patterns: one fit per class (runtime/symmetry.py), on a grid, or where at least
    # two nodes share each pattern on average (not on scattered nodes, nor nearly so)
    mirrors = None
    grid = problem.whole_lattice
    if (
        (grid or (shared and 2 * len(off_u) <= n))
        and settings.share_patterns
        and settings.share_mirrors
        and fitter.least_squares
        and not basis.per_node
        and scale is None
    ):
        symmetries = basis_symmetries(basis, kernel)
        steps = np.asarray(problem.lattice.steps) / problem.h if grid else None
        mirrors = None if symmetries is None else pattern_classes(off_u, mask_u, symmetries, steps)
        if mirrors is not None and table is not None:
            mirrors = replace(mirrors, table=table)
    if layout is not None and mirrors is not None:  # each block's patterns, mapped from the classes found once
        ids, pattern_of = _block_layout(pattern_of, layout)
        gather = pattern_of
        off_u, mask_u = off_u[ids], mask_u[ids]
        mirrors = replace(mirrors, of=mirrors.of[ids], element=mirrors.element[ids], neighbours=mirrors.neighbours[ids])
    sources = None if problem.sources is None else problem.sources[centers]
    nodes = BlockNodes(pattern_of, gather, where, counts, required, labels, sources, settings.max_condition, centers)
    if basis.per_node:  # coordinate-dependent coefficients: a factor per pattern and one per node
        patterns = PatternBlock(problem.module, basis, off_u, mask_u, kernel, settings.local_solve)
        return fitter.fit_node_dependent(patterns, nodes, None if left_all is None else left_all[centers])
    columns = None if scale is None else _column_scale(basis, scale)  # (n, n_free), unshared nodes
    patterns = PatternBlock(problem.module, basis, off_u, mask_u, kernel, settings.local_solve, columns, out, mirrors)
    return fitter.fit(patterns, nodes)


def _block_layout(pattern_of: np.ndarray, step: int) -> tuple[np.ndarray, np.ndarray]:
    """The patterns of a tensor grid's nodes (``pattern_of (N,)``, numbered in the order of their
    index differences' hashes, :func:`_lattice_patterns`) as blocks of ``step`` nodes number
    theirs: each block's patterns in that order, the blocks one after the other. Returns which
    pattern each of those is (``ids``) and each node's number among them. The same operators
    then reach every node as from fits block by block (:func:`lattice_block_size`), and their
    application to the nodal values (``coupling.apply_patterns``, a matrix product per pattern of
    enough nodes) groups the nodes as before, so the local expansions keep their rounding: with
    every block's patterns merged (poisson3d order 4, 27 000 nodes: 343 patterns instead of 441)
    the nodes of a pattern cross that product's threshold together, and the expansions'
    highest-degree coefficients move by up to 1e-9 of their largest."""
    u = int(pattern_of.max(initial=-1)) + 1
    ids, numbered = [], np.empty_like(pattern_of)
    found = 0
    for lo in range(0, len(pattern_of), step):
        block = pattern_of[lo : lo + step]
        present = np.bincount(block, minlength=u) > 0
        rank = np.cumsum(present) - 1
        numbered[lo : lo + len(block)] = rank[block] + found
        ids.append(np.flatnonzero(present))
        found += len(ids[-1])
    return np.concatenate(ids), numbered


def _column_scale(basis, scale: np.ndarray) -> np.ndarray:
    """``scale_i^-degree`` of each free coefficient ``(n, n_free)``: a node's basis in its own
    units (offsets over its spacing) is the common one with these column factors."""
    degree = np.array([sum(e) for _, e in basis.free], dtype=float)
    return scale[:, None] ** -degree[None, :]


def _lattice_patterns(
    index: np.ndarray, mask: np.ndarray, lo: int, classes: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """One node per distinct pattern and each node's pattern, for nodes ``lo, lo + 1, ...`` of a
    tensor grid numbered as its lattice whose supports come from its stencil
    (:func:`lattice_patterns_apply`): there equal index differences ``index[i] - i`` (padding
    apart) are equal integer offsets, so equal scaled offsets up to the coordinates' rounding,
    found without the offsets of every node (half the local work of a 10^5-node grid's
    higher orders). The first node of a pattern is the one :func:`_distinct_patterns` would
    take, so the operators are the same. Given the supports' ``classes`` (:class:`Neighbourhood`),
    only each class's first row is hashed: the same patterns in the same order, without the
    rows of every node."""
    if classes is not None:
        _, first, of_class = np.unique(classes, return_index=True, return_inverse=True)
        by_node = np.argsort(first)  # the classes in the order of their first nodes, as the rows come
        first = first[by_node]
        keys = index[first].astype(np.int64) - (lo + first)[:, None]
        keys[~mask[first]] = np.iinfo(np.int64).max
        order, rank = distinct_rows(keys)
        slot = np.empty(len(by_node), dtype=np.int64)
        slot[by_node] = np.arange(len(by_node))  # class number -> its place in node order
        return first[order], rank[slot[of_class.ravel()]]
    keys = index.astype(np.int64) - np.arange(lo, lo + len(index))[:, None]
    keys[~mask] = np.iinfo(np.int64).max
    return distinct_rows(keys)


def lattice_patterns_apply(lattice, radius: float, h: float) -> bool:
    """Whether :func:`_lattice_patterns` holds for a lattice's stencil supports of this radius:
    a flat index difference names one integer offset while the stencil reaches less than half
    way across the grid on every axis (a wider one could name two offsets by the same difference),
    and the coordinates' rounding is below the 2^-40 of ``h`` to which :func:`_distinct_patterns`
    compares offsets (a box far from the origin, whose nodes' offsets differ in their rounding
    by more, keeps every node's own offsets)."""
    if lattice is None:
        return False
    steps, counts = np.asarray(lattice.steps), np.asarray(lattice.counts)
    reach = np.floor(radius * (1 + 1e-9) / steps)
    origin = np.asarray(lattice.origin)
    magnitude = float(np.max(np.abs(np.concatenate([origin, origin + steps * (counts - 1)]))))
    return bool(np.all(2 * reach < counts)) and magnitude * np.finfo(float).eps < 2.0**-40 * h


#: Neighbours (after the node itself) whose offsets are compared first: where they already tell
#: every node apart (scattered nodes), so do the whole patterns, and the rest is not quantised.
PROBE_SLOTS = 4


def _distinct_patterns(offsets: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One node per distinct neighbour pattern (offsets equal to 2^-40), and each node's pattern
    (:func:`~dtmgen.runtime.distinct.distinct_rows` of the quantised offsets); every node its own,
    in node order, where the first :data:`PROBE_SLOTS` neighbours differ already."""
    n, m = mask.shape
    if m > PROBE_SLOTS + 1:
        probe = slice(1, PROBE_SLOTS + 1)
        first, _ = distinct_rows(_quantised(offsets[:, probe], mask[:, probe]).reshape(n, -1))
        if len(first) == n:
            return np.arange(n), np.arange(n)
    return distinct_rows(_quantised(offsets, mask).reshape(n, -1))


def _quantised(offsets: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Offsets ``(n, m, dim)`` as integers of :data:`QUANTUM` units, padding at ``2^62``."""
    keys = offsets * QUANTUM  # quantised in place: a temporary fewer than np.where(..., np.round(...))
    np.round(keys, out=keys)
    keys[~mask] = 2.0**62
    return keys.astype(np.int64)
