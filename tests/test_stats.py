"""ebvs_hybrid.report.stats: the Wilson interval (against scipy), the median, the prediction error."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ebvs_hybrid
from ebvs_hybrid.hybrid.strategies import predicting_modes
from ebvs_hybrid.report.stats import median, prediction_error, wilson_interval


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


def test_median_skips_missing_values():
    assert median([3.0, None, math.nan, 1.0, 2.0]) == 2.0
    assert median([None, math.nan]) is None
    assert median([]) is None


def test_prediction_error_is_the_largest_gap_on_predicted_samples():
    """Oracle: the gap between the features the law used and the true ones, computed here
    from the arrays, over the samples in a predicting mode."""
    r = ebvs_hybrid.simulate("paper-5.2", strategy="predict", engine="sampled")
    pred = np.isin(r.mode, predicting_modes())
    assert pred.any()
    expected = float(np.nanmax(np.abs(r.controller_features[pred] - r.features[pred])))
    assert prediction_error(r) == pytest.approx(expected, rel=1e-12) and expected > 1.0
    # a run that never predicts has none
    assert prediction_error(ebvs_hybrid.simulate("paper-5.2", strategy="ibvs", engine="sampled")) is None
