"""The sampled engine's driver of one run (:class:`ebvs_hybrid.engines.sampled.single_run.SingleRun`).

What only the single-run driver does, against its contract (the per-frame sequence of
``frame_loop``; the arc structure itself is tests/test_driver.py's): a trigger rule's image
clock (``periodic``: an image every ``m``-th frame, the command held in between, the
switches no jumps), a command delay (the joints wait for the first command, then move as
the undelayed run did, a fraction of a frame's motion for a fraction of a frame), and the
record of a run that ends before its command (a NaN twist and controller features).
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import FIRST_51_Q0_DEG

from ebvs_hybrid import load_scenario
from ebvs_hybrid.analysis.sweep import draw_perturbations
from ebvs_hybrid.engines.sampled.driver import run_sampled


@pytest.mark.parametrize("m", [1, 3, 4])
def test_a_periodic_rule_processes_every_mth_frame_and_holds_in_between(m):
    sc = load_scenario("paper-5.1").replace(image_every=m)
    r = run_sampled(sc, "periodic")
    on = r.mode == "ON"
    k = np.arange(r.frames)
    assert np.array_equal(on, k % m == 0)
    assert r.images_processed == int(on.sum())
    live = np.all(np.isfinite(r.twist), axis=1)
    for i in np.flatnonzero(~on & live):  # the held command is the last image's
        assert np.array_equal(r.twist[i], r.twist[i - i % m]), i
    switched = np.flatnonzero(r.mode[1:] != r.mode[:-1])
    assert m == 1 or switched.size > 10
    assert r.j[-1] == len(r.crossings)  # the rule's switches are no jumps: j counts the crossings


@pytest.mark.parametrize("frames", [1, 2])
def test_a_delay_of_whole_frames_shifts_the_start_of_the_motion(frames):
    """A delay of ``m T``: the joints stay at ``q0`` for ``m`` frames, then take the very
    step the undelayed run took first (its first command acts a full frame)."""
    sc = load_scenario("paper-5.1")
    now = run_sampled(sc, "hold")
    late = run_sampled(sc.replace(delay_s=frames * sc.frame_period), "hold")
    for k in range(1, frames + 1):
        assert np.array_equal(late.q[k], sc.q0)
    np.testing.assert_allclose(late.q[frames + 1] - late.q[frames], now.q[1] - now.q[0], rtol=0, atol=1e-15)


def test_a_delay_of_a_fraction_of_a_frame_moves_by_that_fraction():
    """A delay of ``1.25 T``: over frame 1 the first command acts for ``0.75 T``."""
    sc = load_scenario("paper-5.1")
    now = run_sampled(sc, "hold")
    late = run_sampled(sc.replace(delay_s=1.25 * sc.frame_period), "hold")
    assert np.array_equal(late.q[1], sc.q0)
    np.testing.assert_allclose(late.q[2] - late.q[1], 0.75 * (now.q[1] - now.q[0]), rtol=1e-12, atol=1e-15)


def test_a_run_that_ends_before_its_command_records_none():
    """A fault at the last frame: the run stops before its command (NaN twist and controller
    features there); a converged run's last frame has its command."""
    sc = load_scenario("paper-5.1").replace(hold_frame="camera", limits=False)  # the ideal arm leaves the image
    q0 = np.radians(FIRST_51_Q0_DEG) + np.radians(draw_perturbations(sc, 60, 0, 5)[3])
    left = run_sampled(sc.replace(q0=q0), "hold")
    assert left.outcome == "feature_left_image"
    assert np.all(np.isnan(left.twist[-1])) and np.all(np.isnan(left.controller_features[-1]))
    assert np.all(np.isfinite(left.twist[:-1]))
    done = run_sampled(load_scenario("paper-5.1"), "ibvs")
    assert done.outcome == "converged" and np.all(np.isfinite(done.twist[-1]))
