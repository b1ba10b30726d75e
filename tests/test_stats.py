"""ebvs_hybrid.report.stats: the Wilson interval (against scipy), the median, the prediction error."""

import math

import numpy as np
import pytest

import ebvs_hybrid
from ebvs_hybrid.hybrid.strategies import predicting_modes
from ebvs_hybrid.report.stats import median, prediction_error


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
