"""ebvs_hybrid.scenario.perturbation: the draws, the reasons a start is invalid, the redraws."""

import re

import numpy as np
import pytest

from ebvs_hybrid import load_scenario
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.scenario.perturbation import ATTEMPTS, draw_perturbations, draw_valid_perturbations, invalid_reason

REASONS = {
    "joint": r"joint \d at -?[\d.]+° beyond \[-\d+, \d+\]°",
    "point": r"point \d behind the camera \(depth -?[\d.]+ m, at least 0\.01 m needed\)",
    "feature": r"feature \d outside the image \(u = -?[\d.]+, v = -?[\d.]+ px; the image is 640 × 480 px\)",
}


def _accepted(sc, q) -> bool:
    try:
        sc.replace(q0=q)
    except ModelError:
        return False
    return True


@pytest.mark.parametrize("name", ["paper-5.1", "paper-5.2"])
def test_the_reason_is_none_exactly_when_the_scenario_accepts_the_start(name):
    """Oracle: the scenario's own validation (Scenario.replace), on draws near and far."""
    sc = load_scenario(name)
    kinds = set()
    for scale in (1.0, 6.0):
        for dq in draw_perturbations(sc, 150, 7, scale):
            q = sc.q0 + np.radians(dq)
            why = invalid_reason(sc, q)
            assert (why is None) == _accepted(sc, q), (scale, dq, why)
            if why is not None:
                kind = why.split(" ")[0]
                assert re.fullmatch(REASONS[kind], why), why
                kinds.add(kind)
    assert "feature" in kinds and ("point" in kinds or name == "paper-5.1")


def test_a_joint_beyond_its_limit_is_named_with_its_angle():
    sc = load_scenario("paper-5.1")
    q = sc.q0.copy()
    q[1] = np.radians(97.3)
    assert invalid_reason(sc, q) == "joint 2 at 97.3° beyond [-91, 91]°"
    assert invalid_reason(sc, np.full(7, np.nan)) == "not 7 finite joint angles"


@pytest.mark.parametrize("name", ["paper-5.1", "paper-5.2"])
def test_redrawn_starts_are_valid_and_few_stay_invalid(name):
    """The issue's bar: at most a few per cent invalid in the paper scenarios' own sweeps
    (a third of the first draws leave the image)."""
    sc = load_scenario(name)
    first = draw_perturbations(sc, 200, 0)
    d = draw_valid_perturbations(sc, 200, 0)
    first_bad = np.array([invalid_reason(sc, sc.q0 + np.radians(x)) is not None for x in first])
    assert first_bad.mean() > 0.25  # what the redraw is for
    assert d.invalid.mean() <= 0.03
    for i in range(200):
        valid_now = invalid_reason(sc, sc.q0 + np.radians(d.dq[i])) is None
        assert valid_now != d.invalid[i]
        if not first_bad[i]:  # a valid first draw is kept as drawn
            assert d.attempts[i] == 1 and np.array_equal(d.dq[i], first[i])
        else:
            assert d.attempts[i] > 1 and not np.array_equal(d.dq[i], first[i])
    assert d.redraws == int(d.attempts.sum()) - 200 >= int(first_bad.sum())


def test_run_i_depends_only_on_seed_and_i():
    sc = load_scenario("paper-5.2")
    small, big = draw_valid_perturbations(sc, 6, 3), draw_valid_perturbations(sc, 40, 3)
    np.testing.assert_array_equal(small.dq, big.dq[:6])
    np.testing.assert_array_equal(small.attempts, big.attempts[:6])
    assert not np.array_equal(draw_valid_perturbations(sc, 6, 4).dq, small.dq)
    # by name (cached, read-only) and by object: the same draws
    named = draw_valid_perturbations("paper-5.2", 6, 3)
    np.testing.assert_array_equal(named.dq, small.dq)
    assert not named.dq.flags.writeable


def test_a_run_with_no_valid_draw_keeps_its_first_and_is_marked():
    sc = load_scenario("paper-5.1")
    d = draw_valid_perturbations(sc, 3, 0, scale=400.0, attempts=5)
    assert d.invalid.all() and (d.attempts == 5).all()
    np.testing.assert_array_equal(d.dq, draw_perturbations(sc, 3, 0, 400.0))
    assert ATTEMPTS >= 10
    with pytest.raises(ModelError):
        draw_valid_perturbations(sc, 3, 0, attempts=0)
