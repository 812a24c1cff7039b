"""The consistency self-check of the local fits (runtime/consistency.py) against its definition,
``max |H_i Phi_i - I|`` node by node, and its power to catch an operator that does not reproduce."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from dtmgen import SolveOptions
from dtmgen.runtime import discretise
from dtmgen.runtime.consistency import reproduction_error
from dtmgen.runtime.monomials import monomials

CASES = [
    ("poisson2d", dict(method="dtm4", order=8, spacing=4 / 11, kernel="rsgf", rho=5.0)),  # one field, mirror classes
    ("poisson2d", dict(method="ssph", order=4, spacing=0.5)),
    ("poisson2d", dict(method="dtm4", order=4, spacing=0.25, jitter=0.2)),  # scattered: every node its own
    ("lame", dict(method="dtm4", order=2, spacing=0.25)),  # two fields
    ("diffusion2d", dict(method="dtm4", order=4, spacing=0.25)),  # a node-dependent basis
]


def _checked(d) -> np.ndarray:
    """The nodes the check looks at where it checks one node per pattern in use (every case here)."""
    candidates = np.flatnonzero(d.required)
    if d.fits.left is None:
        _, first = np.unique(d.fits.pattern[candidates], return_index=True)
        candidates = candidates[first]
    return candidates


def _definition(d, nodes) -> float:
    """``max |H_i Phi_i - I|`` one node at a time, written out: the node's basis functions at its
    neighbours' scaled offsets (zero at padding) and its operator."""
    basis, fits, nb = d.basis, d.fits, d.neighbours
    largest = 0.0
    for i in nodes:
        offsets = (d.nodes.points[nb.index[i]] - d.nodes.points[i]) / d.h
        mono = monomials(d.module.EXPONENTS, offsets)  # (m, n_e)
        reduction = basis.reduction[i] if basis.per_node else basis.reduction  # (F, n_e, n_free)
        phi = np.stack([mono @ r for r in reduction], axis=1)  # (m, F, n_free)
        phi[~nb.mask[i]] = 0.0
        operator = fits.patterns[fits.pattern[i]]  # (n_t, m, F)
        if fits.left is not None:
            operator = (fits.left[i] @ operator.reshape(operator.shape[0], -1)).reshape(-1, *operator.shape[1:])
        product = operator.reshape(len(operator), -1) @ phi.reshape(-1, phi.shape[-1])
        largest = max(largest, float(np.max(np.abs(product - np.eye(basis.n_free)))))
    return largest


@pytest.mark.parametrize("scene, options", CASES)
def test_the_check_is_its_definition(scene, options):
    d = discretise(scene, SolveOptions(**options))
    args = (d.module, d.basis, d.fits, d.nodes.points, d.neighbours, d.h, d.required)
    checked = reproduction_error(*args)
    expected = _definition(d, _checked(d))
    assert checked < 1e-8
    assert abs(checked - expected) <= 1e-14 + 1e-6 * expected


def test_the_check_names_one_wrong_entry_of_a_mirrored_operator():
    d = discretise("poisson2d", SolveOptions(method="dtm4", order=8, spacing=4 / 11, kernel="rsgf", rho=5.0))
    args = (d.module, d.basis, d.fits, d.nodes.points, d.neighbours, d.h, d.required)
    assert reproduction_error(*args) < 1e-10
    # a pattern in use that is the mirror image of another one's fit, on a node near the boundary
    node = int(np.flatnonzero(d.required & (d.nodes.points[:, 0] > 3.5))[0])
    patterns = d.fits.patterns.copy()
    patterns[d.fits.pattern[node], 3, 5, 0] += 1e-5  # one weight of one free coefficient
    wrong = replace(d.fits, patterns=patterns)
    assert reproduction_error(d.module, d.basis, wrong, *args[3:]) > 1e-7
