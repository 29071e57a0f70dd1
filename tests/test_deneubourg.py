"""Deneubourg probabilities and CacheCons' probabilistic cache selection."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from behaviours.deneubourg import (
    absolute_cache_probability,
    deposit_probability,
    pick_up_probability,
    relative_cache_probability,
)

sizes = st.floats(0.0, 1e4)
ks = st.floats(0.01, 1e3)


def test_paper_values_fig3():
    # k1 = 1: a single puck is picked up with probability 1/4, a pair with 1/9.
    assert pick_up_probability(1) == 0.25
    assert pick_up_probability(2) == pytest.approx(1 / 9)
    assert pick_up_probability(0) == 1.0
    # k2 = 8: a cluster of 8 is joined with probability 1/4, of 24 with 9/16.
    assert deposit_probability(8) == 0.25
    assert deposit_probability(24) == pytest.approx(9 / 16)
    assert deposit_probability(0) == 0.0
    assert deposit_probability(1) == pytest.approx(1 / 81)


def test_other_constants():
    assert pick_up_probability(3, k1=3) == 0.25
    assert deposit_probability(2, k2=2) == 0.25
    assert absolute_cache_probability(40) == 0.25
    assert absolute_cache_probability(10, k=10) == 0.25


def test_negative_constant_means_always():
    assert pick_up_probability(100, k1=-1) == 1.0
    assert deposit_probability(1, k2=-1) == 1.0
    assert absolute_cache_probability(1, k=-1) == 1.0
    assert relative_cache_probability(5, 4, k=-1) == 1.0
    assert relative_cache_probability(4, 4, k=-1) == 0.0
    np.testing.assert_array_equal(pick_up_probability(np.arange(4), k1=-2), np.ones(4))


@given(sizes, sizes, ks)
def test_monotone_and_bounded(a, b, k):
    lo, hi = min(a, b), max(a, b)
    pu_lo, pu_hi = pick_up_probability(lo, k1=k), pick_up_probability(hi, k1=k)
    de_lo, de_hi = deposit_probability(lo, k2=k), deposit_probability(hi, k2=k)
    assert 0.0 <= pu_hi <= pu_lo <= 1.0
    assert 0.0 <= de_lo <= de_hi <= 1.0


@given(sizes, ks)
def test_pick_up_and_deposit_are_complementary_forms(s, k):
    # sqrt(p_pu) + sqrt(p_de) = 1 when k1 = k2.
    total = math.sqrt(pick_up_probability(s, k1=k)) + math.sqrt(deposit_probability(s, k2=k))
    assert total == pytest.approx(1.0)


def test_relative_selection_fixes_bug_3():
    # d > 0: the deposit form in d.
    assert relative_cache_probability(12, 4) == 0.25
    assert relative_cache_probability(5, 4) == pytest.approx(1 / 81)
    # d <= 0: never.  The original's (d / (8 + d))**2 is >= 1 for -8 < d <= -4,
    # infinite at d = -8, and > 1 below that.
    cases = [(4, 4), (0, 4), (1, 5), (1, 6), (2, 11), (1, 20), (0, 1000)]
    original = [((s - m) / (8 + s - m)) ** 2 for s, m in cases]
    assert sum(p >= 1 for p in original) == 6  # all but d = 0 were accepted for sure
    for s, m in cases:
        assert relative_cache_probability(s, m) == 0.0
    assert relative_cache_probability(0, 8) == 0.0  # the original divides by zero here


@given(sizes, sizes, ks)
def test_relative_selection_bounded_and_monotone(s, m, k):
    p = relative_cache_probability(s, m, k=k)
    assert 0.0 <= p <= 1.0
    if s <= m:
        assert p == 0.0
    assert relative_cache_probability(s + 1.0, m, k=k) >= p


def test_vectorised_matches_scalar():
    s = np.array([0, 1, 2, 5, 8, 40, 100])
    m = np.array([0, 3, 1, 5, 2, 50, 10])
    for func in (pick_up_probability, deposit_probability, absolute_cache_probability):
        out = func(s)
        assert isinstance(out, np.ndarray)
        assert out.dtype == np.float64
        np.testing.assert_array_equal(out, [func(float(v)) for v in s])
    out = relative_cache_probability(s, m)
    np.testing.assert_array_equal(
        out, [relative_cache_probability(float(a), float(b)) for a, b in zip(s, m, strict=True)]
    )
    # Broadcasting: one remembered size against many candidates.
    np.testing.assert_array_equal(
        relative_cache_probability(s, 4), [relative_cache_probability(int(v), 4) for v in s]
    )
    assert relative_cache_probability(np.array(12), 4) == 0.25  # 0-d in -> float out


def test_scalar_returns_python_float():
    assert type(pick_up_probability(1)) is float
    assert type(relative_cache_probability(3, 1)) is float


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: pick_up_probability(-1), "size must be"),
        (lambda: deposit_probability(np.array([1, -2])), "size must be"),
        (lambda: deposit_probability(math.nan), "size must be"),
        (lambda: absolute_cache_probability(math.inf), "size must be"),
        (lambda: relative_cache_probability(1, -1), "remembered_size must be"),
        (lambda: pick_up_probability(1, k1=0), "k1 must be"),
        (lambda: deposit_probability(1, k2=math.nan), "k2 must be"),
        (lambda: relative_cache_probability(1, 0, k=0), "k must be"),
    ],
)
def test_validation(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_doctests():
    import doctest

    import behaviours.deneubourg

    assert doctest.testmod(behaviours.deneubourg).failed == 0
