"""The assembly's rows on scattered nodes (runtime/assembly.py): a row that takes one free
coefficient (a DTM node's own value, ``T_i - u_i(x_i) = 0``) reads that coefficient's operator rows
alone, and its values are those of the whole product ``L U R~ H_i`` over every free coefficient,
bit for bit, for one field (poisson2d) and two (Kirsch); a pattern per node with the nodes not in
one run (boundary nodes between them) and in one run."""

from __future__ import annotations

import numpy as np
import pytest

from dtmgen import SolveOptions
from dtmgen.runtime import jittered_grid
from dtmgen.runtime.assembly import _coefficient_operator, assemble
from dtmgen.runtime.local import ScaledBasis
from dtmgen.runtime.solver import discretise, prepare
from dtmgen.scene import load_scene


@pytest.mark.parametrize(("name", "spacing"), [("poisson2d", 0.08), ("kirsch", 0.4)])
def test_a_one_coefficient_row_is_the_whole_product_bit_for_bit(name, spacing):
    scene = load_scene(name)
    setup = prepare(scene, SolveOptions(method="dtm4", order=4), nodes=jittered_grid(scene, spacing, 0.2))
    fits = discretise(scene, setup=setup).fits
    assert len(fits.patterns) == setup.nodes.count  # scattered: a pattern per node
    basis = ScaledBasis.from_module(setup.module, setup.h)
    F, ne = basis.fields, len(basis.exponents)
    matrix = assemble(setup.module, basis, setup.nodes, setup.neighbours, fits, setup.sources).matrix
    interior = setup.nodes.interior
    assert np.any(np.diff(interior) > 1) and len(interior) > 10  # not one run of nodes
    for f in range(F):
        L = np.zeros(F * ne)
        L[f * ne] = -1.0
        on_free = _coefficient_operator(basis, L[None])[0][0]
        assert np.count_nonzero(on_free) == 1  # one free coefficient: the shortcut's case
        whole = (on_free @ fits.patterns[interior].reshape(len(interior), basis.n_free, -1)).reshape(
            len(interior), -1, F
        )  # the whole product, every free coefficient
        for r, i in enumerate(interior):
            expected = np.zeros(matrix.shape[1])
            np.add.at(expected, fits.index[i][:, None] * F + np.arange(F), whole[r])
            expected[i * F + f] += 1.0  # the node's own value
            row = matrix.getrow(i * F + f).toarray()[0]
            assert np.array_equal(row, expected), f"row of node {i}, field {f}"
