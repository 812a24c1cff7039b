"""The runtime's monomials of a local expansion against the power rule written out."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dtmgen.runtime.monomials import monomials
from dtmgen.transform.multiindex import graded_exponents


def power_rule(exponents, offsets, derivative):
    """``prod_axis e! / (e - k)! x^(e - k)`` (zero where ``k > e``), one monomial at a time."""
    out = np.ones(offsets.shape[:-1] + (len(exponents),))
    for j, e in enumerate(exponents):
        for axis, (p, k) in enumerate(zip(e, derivative, strict=True)):
            factor = math.perm(int(p), k) if k <= p else 0
            out[..., j] *= factor * offsets[..., axis] ** max(int(p) - k, 0)
    return out


@settings(max_examples=40, deadline=None)
@given(
    dim=st.integers(1, 3),
    order=st.integers(0, 7),
    derivative=st.lists(st.integers(0, 4), min_size=3, max_size=3),
    seed=st.integers(0, 2**16),
)
def test_monomials_follow_the_power_rule(dim, order, derivative, seed):
    exponents = np.array(graded_exponents(dim, order))
    offsets = np.random.default_rng(seed).uniform(-1.5, 1.5, (4, 3, dim))
    got = monomials(exponents, offsets, tuple(derivative[:dim]))
    assert got.shape == (4, 3, len(exponents))
    expected = power_rule(exponents, offsets, derivative[:dim])
    assert np.allclose(got, expected, rtol=1e-13, atol=1e-13 * np.abs(expected).max(initial=1.0))


def test_monomials_default_to_the_values_and_refuse_a_wrong_dimension():
    exponents = np.array(graded_exponents(2, 3))
    offsets = np.array([[0.5, -2.0]])
    assert np.array_equal(monomials(exponents, offsets), monomials(exponents, offsets, (0, 0)))
    assert monomials(exponents, offsets)[0].tolist() == [0.5**a * (-2.0) ** b for a, b in exponents]
    with pytest.raises(ValueError, match="coordinates"):
        monomials(exponents, np.zeros((4, 3)))
    with pytest.raises(ValueError, match="one order per coordinate"):
        monomials(exponents, offsets, (1,))


def test_a_derivative_beyond_the_power_is_zero_even_where_the_offset_overflows():
    """The annihilated factor is set to zero, not multiplied by zero (inf * 0 would be nan)."""
    exponents = np.array([[3, 1], [0, 2]])
    offsets = np.array([[1e200, 1.0]])
    with np.errstate(over="ignore"):
        got = monomials(exponents, offsets, (0, 2))
    assert got.tolist() == [[0.0, 2.0]]
