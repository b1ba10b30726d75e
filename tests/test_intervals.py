"""ebvs_hybrid.analysis.intervals: the Wilson interval against its known value and scipy's."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ebvs_hybrid.analysis.intervals import wilson_interval


def test_wilson_known_value_and_scipy():
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.4901624715, abs=1e-9) and hi == pytest.approx(0.9433178485, abs=1e-9)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 1.0
    assert all(math.isnan(x) for x in wilson_interval(0, 0))
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


@settings(max_examples=60)
@given(st.integers(1, 300).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_wilson_matches_scipy(kn):
    from scipy.stats import binomtest

    k, n = kn
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(ci.low, abs=1e-9) and hi == pytest.approx(ci.high, abs=1e-9)
    assert 0 <= lo <= k / n <= hi <= 1
