"""Benchmark: the global matrix and DTM-II's two-hop product with and without their negligible
entries (runtime/negligible.py; docs/methods.md, "Negligible entries").

Each case is discretised twice in one process, once with the two drops switched off (the global
matrix's entries at or below 2^-53 of their equilibrated row, and the DTM-III operators' and the
two-hop rows' weights before the product); then, alternated over three rounds, best of 50, the
banded LU with its solve and condition estimate on each matrix, and for DTM-II the partial
products of the distinct two-hop rows.
"""

from __future__ import annotations

import numpy as np
from cases import thesis_sized
from timing import best_ms, machine_speed

from dtmgen.runtime import coupling, discretise, local, solver
from dtmgen.runtime.linear import _banded_form, _direct_banded, _unknown_order

ROUNDS = 3  # and best of 50 each
PRUNE, DROP = coupling.prune_negligible, solver.drop_negligible


def switch(on: bool) -> None:
    coupling.prune_negligible = local.prune_negligible = PRUNE if on else (lambda rows: rows)
    solver.drop_negligible = DROP if on else (lambda matrix: 0)


def counting_products(seen: list[int]):
    """``Coupling._product`` that also records the partial products of its rows' product."""
    original = coupling.Coupling._product

    def spy(self, nodes, blocks, own=None):
        out = original(self, nodes, blocks, own)  # prunes ``blocks`` in place when the drops are on
        right = coupling.sparse_from_dense(self.operators[self.operator_pattern], self.index, len(self.index))
        right.eliminate_zeros()
        lengths = np.diff(right.indptr).reshape(len(self.index), -1)  # per node and free coefficient
        weights = blocks.reshape(len(nodes), self.index.shape[1], -1) != 0  # (rows, m, n_free)
        seen.append(int((weights * lengths[self.index[nodes]]).sum()))  # (the one-hop parts add m F a row)
        return out

    return spy


def main() -> None:
    print(machine_speed())
    head = ("case", "entries", "band kl", "LU + solve + cond (ms)", "two-hop partial products")
    print(f"{head[0]:<22} {head[1]:>17} {head[2]:>11} | {head[3]:>23} | {head[4]:>25}")
    for label, scene, opts in thesis_sized():
        made = {}
        for on in (False, True):
            switch(on)
            seen: list[int] = []
            original = coupling.Coupling._product
            coupling.Coupling._product = counting_products(seen)
            try:
                d = discretise(scene, **opts)
            finally:
                coupling.Coupling._product = original
            permutation, kl, ku, band = _banded_form(d.matrix, None, _unknown_order(d.band_order, d.basis.fields))
            made[on] = (d, kl, (permutation, kl, ku, band), seen[-1] if seen else None)
        switch(True)
        times = {False: [], True: []}
        for _ in range(ROUNDS):
            for on in (False, True):
                d, _, (permutation, kl, ku, band), _ = made[on]
                times[on].append(
                    best_ms(lambda: _direct_banded(d.matrix, d.rhs, (permutation, kl, ku, band.copy(order="F")), 1e14))  # noqa: B023
                )
        off, on = made[False], made[True]
        products = "" if off[3] is None else f"{off[3]:.3g} -> {on[3]:.3g}"
        print(
            f"{label:<22} {off[0].matrix.nnz:>7} -> {on[0].matrix.nnz:>7} {off[1]:>4} -> {on[1]:>4} | "
            f"{min(times[False]):>9.3f} -> {min(times[True]):>9.3f} | {products:>25}"
        )
    print(machine_speed())


if __name__ == "__main__":
    main()
