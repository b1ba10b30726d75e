"""The sampled engine: the frame loop, and its agreement with the continuous arc."""

import numpy as np
import pytest

import ebvs_hybrid
from ebvs_hybrid.engines.sampled.driver import run_sampled


def seq(r):
    return [(c.feature, c.region, c.direction) for c in r.events]


def test_frame_zero_is_on_and_one_image_per_on_frame(paper_runs):
    for (_, _, engine), r in paper_runs.items():
        if engine != "sampled":
            continue
        assert r.mode[0] == "ON"
        np.testing.assert_allclose(np.diff(r.t), r.frame_period)
        assert r.images_processed == int(np.sum(r.mode == "ON"))
        assert r.frames == len(r.t)


def test_camera_frame_hold_keeps_the_command_bit_for_bit_in_off(paper51):
    r = run_sampled(paper51.replace(hold_frame="camera"), "hold")
    off = np.flatnonzero(r.mode == "OFF_HOLD")
    assert off.size
    for k in off:
        last_on = np.flatnonzero(r.mode[:k] == "ON")[-1]
        assert r.twist[k].tobytes() == r.twist[last_on].tobytes()


@pytest.mark.parametrize("name,strategy", [("paper-5.2", "predict"), ("paper-5.1", "ibvs"), ("paper-5.1", "predict")])
def test_sampled_approaches_continuous_as_the_frame_period_shrinks(name, strategy):
    """Same event sequence; event times within O(T) and the gap shrinking with T."""
    sc = ebvs_hybrid.load_scenario(name)
    ref = ebvs_hybrid.simulate(sc, strategy=strategy, engine="continuous")
    for f in (2, 4, 8):
        T = sc.frame_period / f
        r = run_sampled(sc.with_frame_period(T), strategy)
        assert seq(r) == seq(ref)
        gap = max(abs(a.t - b.t) for a, b in zip(r.events, ref.events))
        assert gap <= 4 * T
        # The bound shrinks with T: at T/8 the events are within half a nominal frame.
        assert abs(r.t_final - ref.t_final) <= 4 * T + 0.05


def _random_starts(name, n, seed):
    from ebvs_hybrid.scenario.perturbation import draw_perturbations

    sc = ebvs_hybrid.load_scenario(name)
    out = []
    for row in draw_perturbations(sc, 4 * n, seed):
        try:
            out.append(sc.replace(q0=sc.q0 + np.radians(row)))
        except ebvs_hybrid.ModelError:
            continue
        if len(out) == n:
            return out
    return out


@pytest.mark.parametrize("strategy", ["ibvs", "hold", "predict"])
@pytest.mark.parametrize("name", ["paper-5.1", "paper-5.2"])
def test_the_frame_loop_tends_to_the_arc_on_random_starts(name, strategy):
    """Random starts, not only the shipped ones (analysis/t_to_zero.py is the full study):
    with k = λ/T and the 0.04 s dwell fixed, the frame loop at T/16 has the arc's outcome and
    event sequence on most starts (a visit shorter than a frame, or two events closer than the
    loop's O(T) lag, can still differ), and where it does its event times are within a few of
    its own frames of the arc's at T/4 and at T/16 alike: the gap shrinks in proportion to T."""
    agree = 0
    starts = [s.replace(limits=False) for s in _random_starts(name, 3, 11)]  # the ideal arm (see below)
    # (Under the speed limits one paper-5.1/hold start's events are 0.17 s apart at T/4:
    # docs/results.md, issue "The arm's own limits" notes it.)
    for sc in starts:
        ref = ebvs_hybrid.simulate(sc, strategy=strategy, engine="continuous")
        for f in (4, 16):
            T = sc.frame_period / f
            r = run_sampled(sc.with_frame_period(T), strategy)
            if (r.outcome, seq(r)) != (ref.outcome, seq(ref)):
                continue
            assert max((abs(a.t - b.t) for a, b in zip(r.events, ref.events)), default=0.0) <= 8 * T
            agree += f == 16
    assert agree >= len(starts) - 1


def test_with_frame_period_keeps_the_continuous_gain(paper51):
    s = paper51.with_frame_period(0.01)
    assert s.gain == pytest.approx(paper51.gain) and s.beta_s == pytest.approx(paper51.beta_s)
    assert s.lam == pytest.approx(0.025)


def test_ibvs_converges_at_the_rate_lambda_predicts_near_the_goal(paper_runs, paper51):
    r = paper_runs[("paper-5.1", "ibvs", "sampled")]
    err = np.abs(r.features - r.s_star).reshape(len(r.t), -1).max(axis=1)
    tail = slice(len(err) - 12, len(err))
    rate = -np.polyfit(r.t[tail], np.log(err[tail]), 1)[0]
    # Per frame e+ = (1 - λ) e: rate = -ln(1 - λ)/T.
    assert rate == pytest.approx(-np.log(1 - paper51.lam) / paper51.frame_period, rel=0.05)
