"""ebvs_hybrid.scenario.target_points: the rule on the desired features, N ≥ 4 points of 2N
numbers, distinct, four of them with no three on a line; every refusal one line naming
``target.desired_features_px`` (the scenarios of N points: tests/test_npoints.py)."""

from __future__ import annotations

import numpy as np
import pytest

from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.scenario.target_points import (
    FEATURES_ALLOWED,
    FEATURES_FIELD,
    MIN_POINTS,
    check_features,
    features_from_list,
)

SEED = [249, 156, 382, 156, 388, 305, 247, 304]


def _refused(call, *args) -> str:
    with pytest.raises(ModelError) as exc:
        call(*args)
    msg = str(exc.value)
    assert msg.startswith(FEATURES_FIELD + ": got ") and "\n" not in msg
    return msg


@pytest.mark.parametrize("n", [4, 5, 6, 8, 13])
def test_any_even_count_of_at_least_eight_numbers(n):
    rng = np.random.default_rng(n)
    flat = rng.uniform(100, 500, 2 * n).round(1).tolist()
    s = features_from_list(flat)
    assert s.shape == (2, n)
    assert s[:, 1].tolist() == flat[2:4]  # u1, v1, u2, v2, ...: column i is point i
    assert check_features(s) is s


@pytest.mark.parametrize(
    "value",
    [SEED[:6], SEED[:7], SEED + [1], [], [1, 2, 3], "249, 156", None, SEED[:7] + [True], SEED[:7] + ["x"]],
)
def test_three_points_an_odd_count_or_not_numbers_is_the_one_line(value):
    assert _refused(features_from_list, value).endswith("allowed: " + FEATURES_ALLOWED)
    assert FEATURES_ALLOWED == "an even number 2N of pixel coordinates, N ≥ 4" and MIN_POINTS == 4


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), 2e5, 10**400])
def test_non_finite_or_far_pixels_are_refused(bad):
    _refused(features_from_list, SEED[:7] + [bad])


def test_an_array_of_the_wrong_shape_is_refused():
    s = features_from_list(SEED)
    for bad in (s[:, :3], s.T, s.ravel(), np.vstack([s, s[:1]])):
        _refused(check_features, bad)


def test_four_points_the_seed_rule_unchanged():
    s = features_from_list([100, 100, 200, 100, 300, 100, 150, 300])
    assert "four distinct points, no three on a line (features 1, 2, 3 are)" in _refused(check_features, s)
    s = features_from_list([100, 100, 100.5, 100, 300, 300, 100, 300])
    assert "(features 1, 2, 3 are)" in _refused(check_features, s)


def test_more_points_may_have_three_on_a_line_but_not_all():
    grid = features_from_list([150, 150, 250, 150, 350, 150, 150, 300, 250, 300, 350, 300])  # a 3 x 2 grid
    assert check_features(grid).shape == (2, 6)
    line = features_from_list([100 + 40 * i for i in range(5) for _ in (0, 1)])  # five on the diagonal
    assert "four have no three on a line" in _refused(check_features, line)
    # all on a line but one: every four of them hold three on the line
    fan = features_from_list([100, 100, 200, 100, 300, 100, 400, 100, 250, 300])
    assert "four have no three on a line" in _refused(check_features, fan)


def test_coincident_points_are_named():
    s = features_from_list(SEED + [382.5, 156.2])
    assert "distinct points (features 2, 5 coincide)" in _refused(check_features, s)
