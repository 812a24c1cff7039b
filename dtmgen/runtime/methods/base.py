"""What every method's local fit shares: the block of distinct neighbour patterns it fits, the
nodes that take them, the named result, and the interface a method module implements.

A method (:class:`LocalMethod`) turns one block of nodes into ``a_i = H_i T_nbr + o_i``: the
operators ``H`` per distinct neighbour pattern (:class:`PatternBlock`) and, per node
(:class:`BlockNodes`), its pattern, its offset ``o_i`` from the known part and the condition of its
local system (:class:`BlockFit`). Which method a name means is the registry's
(:mod:`dtmgen.runtime.methods`); the blocks, the patterns and the threads are ``local_fits``'s
(:mod:`dtmgen.runtime.local`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from ..local_algebra import LocalSystemError, _check
from ..threads import map_blocks

if TYPE_CHECKING:
    from ..coupling import Coupling
    from ..local import ScaledBasis
    from ..neighbours import Neighbourhood


@dataclass(frozen=True)
class PatternBlock:
    """The distinct neighbour patterns of one block of nodes, as a method fits them: each
    pattern's neighbour offsets over ``h`` ``(u, m, dim)`` and mask ``(u, m)`` (1 at a neighbour,
    0 at padding), the kernel at those offsets (in each node's own units where the spacing
    varies), the generated module and its basis in offsets over ``h``, how least-squares systems
    are solved (``local_solve``), and with a varying spacing the equilibration of each pattern's
    basis columns ``columns (u, n_free)`` (its node's ``scale^-degree``). ``out``, where given,
    is the array (at least ``u`` rows) the operators are written into: a block's rows of the
    operators of all nodes, which then need no copy into one array. ``mirrors``, where given,
    groups the patterns into mirror-image classes whose representatives alone are fitted
    (:mod:`dtmgen.runtime.symmetry`)."""

    module: object
    basis: ScaledBasis
    offsets: np.ndarray
    mask: np.ndarray
    kernel: object
    local_solve: str = "qr"
    columns: np.ndarray | None = None
    out: np.ndarray | None = None
    mirrors: object | None = None

    @property
    def count(self) -> int:
        return len(self.mask)

    def operators(self, shape: tuple[int, ...]) -> np.ndarray:
        """The array the patterns' operators ``(u, *shape)`` are written into (``out``'s first rows)."""
        return np.empty((self.count, *shape)) if self.out is None else self.out[: self.count]

    def placed(self, operators: np.ndarray) -> np.ndarray:
        """``operators`` in ``out`` (copied there unless they are already its rows)."""
        if self.out is None or np.may_share_memory(operators, self.out):
            return operators
        self.out[: len(operators)] = operators
        return self.out[: len(operators)]

    def rows(self, batch: slice) -> PatternBlock:
        """The patterns of one batch (their kernel, in each node's units, and column scaling kept)."""
        columns = None if self.columns is None else self.columns[batch]
        kernel = kernel_rows(self.kernel, batch)
        return PatternBlock(
            self.module, self.basis, self.offsets[batch], self.mask[batch], kernel, self.local_solve, columns
        )


@dataclass(frozen=True)
class BlockNodes:
    """The nodes of one block: the pattern each takes (``pattern (n,)``, and ``gather``, the index
    that takes a per-pattern array to the nodes: ``slice(None)`` where every node is its own
    pattern), their coordinates, neighbour counts, whether their fit enters the global system
    (``required``), their global numbers (``labels``, for messages), their source transforms and
    the condition number past which a fit is refused. ``centers`` is the block's slice of all
    nodes (the rows of a node-dependent basis)."""

    pattern: np.ndarray
    gather: slice | np.ndarray
    where: np.ndarray
    counts: np.ndarray
    required: np.ndarray
    labels: range
    sources: np.ndarray | None
    max_condition: float
    centers: slice

    @property
    def count(self) -> int:
        return len(self.pattern)

    def check(self, condition: np.ndarray, label: str) -> None:
        """Refuse the block if a required node's local system is conditioned past the limit
        (:class:`~dtmgen.runtime.local_algebra.LocalSystemError` naming the node)."""
        _check(condition, self.where, self.counts, self.max_condition, label, self.required, self.labels)


@dataclass(frozen=True)
class BlockFit:
    """One block's fits: the operators of its distinct patterns ``(u, n_free, m, F)`` (with a
    node-dependent basis the right factors ``(u, n_t, m, F)``, each node's operator ``left_i @
    operators[pattern_i]``), each node's pattern, offset ``(n, n_free)`` and condition ``(n,)``, and
    whatever the method's :meth:`LocalMethod.coupling` needs of the block (DTM-II's two-hop terms)."""

    operators: np.ndarray
    pattern: np.ndarray
    offset: np.ndarray
    condition: np.ndarray
    left: np.ndarray | None = None
    coupling: object | None = None


class LocalMethod:
    """A method's local fit: what distinguishes it from the others, as flags the shared driver
    reads and the fit of a block of patterns.

    ``least_squares``: a weighted least-squares fit, where a neighbour at the support radius (whose
    weight vanishes there) does not count towards the unknowns; ``varying_spacing``: the fit takes
    each node's kernel in its own spacing; ``node_dependent``: it fits expansions whose reduction
    depends on the node (coordinate-dependent coefficients, Newton's linearisations);
    ``couples_neighbours``: its rows reach the neighbours' own fits, so every node is fitted in one
    block and :meth:`coupling` joins them afterwards."""

    name: ClassVar[str]
    #: The thesis's equations of the method (docs/methods.md has the reading of each).
    thesis: ClassVar[str]
    least_squares: ClassVar[bool] = False
    varying_spacing: ClassVar[bool] = True
    node_dependent: ClassVar[bool] = False
    couples_neighbours: ClassVar[bool] = False

    def fit(self, patterns: PatternBlock, nodes: BlockNodes) -> BlockFit:
        """The fits of a block whose basis is the same at every node."""
        raise NotImplementedError

    def fit_node_dependent(self, patterns: PatternBlock, nodes: BlockNodes, left: np.ndarray | None) -> BlockFit:
        """The fits of a block whose reduced basis depends on the node (``basis.per_node``): per
        pattern right factors and per node left factors, written into ``left`` where given."""
        raise LocalSystemError(
            f"{self.name} does not support coordinate-dependent coefficients; use dtm3, dtm4 or ssph"
        )

    def left_width(self, basis: ScaledBasis, width: int) -> int:
        """Columns ``n_t`` of each node's left factor with a node-dependent basis (``width``: the
        padded neighbour count)."""
        return basis.n_free

    def coupling(
        self, basis: ScaledBasis, neighbours: Neighbourhood, sources, offset: np.ndarray, pattern, last: BlockFit
    ) -> tuple[Coupling | None, np.ndarray]:
        """The coupling between the nodes' fits, and the offsets with its share (none here)."""
        return None, offset

    def __repr__(self) -> str:
        return f"<local method {self.name}: {self.thesis}>"


#: Nodes per batch of :func:`known_offset`'s per-node products on shared patterns (their gathered
#: ``(n_free, n_s)`` factors: 2 MiB at 25 free coefficients from 10 sources).
OFFSET_BATCH = 1024


def known_offset(G_u: np.ndarray, known: np.ndarray, gather, sources: np.ndarray) -> np.ndarray:
    """``o_n = -sum_{f,e} G[p(n), :, f, e] c~_known[n, e, f]`` with ``c~_known = K~ s_n`` (the
    known part from node ``n``'s source transforms ``s_n``): each pattern's ``G`` and ``K~``
    combine once into ``(u, n_free, n_s)``, then one small product per node, with no per-node
    copy of the known coefficients. Where the nodes share patterns (``gather`` an index) the
    products run in batches of :data:`OFFSET_BATCH` nodes over the threads (a tensor grid's nodes
    are fitted in one block); each node's product is the same either way, bit for bit."""
    u, k = G_u.shape[:2]
    per_source = (G_u.reshape(u * k, -1) @ known.reshape(-1, known.shape[-1])).reshape(u, k, -1)  # BLAS, not einsum
    n = len(sources)
    if isinstance(gather, slice) or n <= OFFSET_BATCH:
        return -(per_source[gather] @ sources[:, :, None])[..., 0]
    out = np.empty((n, k))

    def batch(lo: int) -> None:
        at = slice(lo, min(n, lo + OFFSET_BATCH))
        np.negative((per_source[gather[at]] @ sources[at, :, None])[..., 0], out=out[at])

    map_blocks(batch, range(0, n, OFFSET_BATCH))
    return out


class ScaledKernel:
    """A kernel taken at each node's offsets over its own spacing (``offsets / scale_i``)."""

    def __init__(self, kernel, scale: np.ndarray):
        self.kernel, self.scale = kernel, scale
        self.radius = kernel_radius(kernel)

    def __call__(self, offsets, derivative=None):
        return self.kernel(offsets / self.scale[:, None, None], derivative)


def kernel_rows(kernel, rows: slice):
    """The kernel of a batch of patterns: a kernel in each node's own units keeps its batch's spacings."""
    return ScaledKernel(kernel.kernel, kernel.scale[rows]) if isinstance(kernel, ScaledKernel) else kernel


def kernel_radius(kernel) -> float:
    """The support radius (in scaled offsets) of a kernel, through its timing and scaling wrappers."""
    while not hasattr(kernel, "radius"):
        kernel = kernel.kernel
    return kernel.radius
