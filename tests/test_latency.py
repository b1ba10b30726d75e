"""Delay and processing time (ebvs_hybrid.servo.latency) and the engines that apply them: the
queue against a brute-force integral, a delay of k frames is the command shifted k frames, a
half-frame delay averages two commands, the engines agree, the batch path, the coverage."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ebvs_hybrid
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.hybrid.automaton import Automaton
from ebvs_hybrid.servo.latency import CommandQueue, Latency, roi_area


def test_the_region_of_interest_is_the_grown_box_clipped_to_the_image():
    uv = np.array([[10.0, 100.0, 50.0], [5.0, 40.0, 20.0]])
    assert roi_area(uv, 0.0, 640, 480) == 90.0 * 35.0
    assert roi_area(uv, 10.0, 640, 480) == (110.0 - 0.0) * (50.0 - 0.0)  # clipped at u = 0 and v = 0
    lat = Latency(0.01, 0.02, 1e-6, 0.0, 0.04, 640, 480)
    assert lat.image_frames(uv) == pytest.approx((0.03 + 1e-6 * 3150) / 0.04)
    assert lat.command_frames() == 0.25 and Latency(0.08, 0, 0, 0, 0.04, 1, 1).command_frames() == 2.0


def test_a_newer_command_is_never_overridden_by_an_older_one():
    q = CommandQueue(1)
    q.push(3.0, [1.0])  # issued first, slow (processing)
    q.push(2.0, [2.0])  # issued later, fast: acts from 2 and the older one never acts after it
    assert [q.acting(t)[0] for t in (1.0, 2.0, 3.5)] == [0.0, 2.0, 2.0]
    assert q.next_change(0.0) == 2.0


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 4.0), st.floats(-1.0, 1.0)), min_size=1, max_size=6))
def test_the_frame_average_is_the_integral_of_the_acting_command(cmds):
    q, ref = CommandQueue(1), CommandQueue(1)
    issued = []
    for k in range(6):  # command i is issued at frame i and acts `lag` frames later
        if k < len(cmds):
            lag, v = cmds[k]
            q.push(k + lag, [v])
            ref.push(k + lag, [v])
            issued.append(k)
        got = q.average(float(k), k + 1.0)[0]
        ts = k + (np.arange(20000) + 0.5) / 20000  # midpoint rule on the brute-force acting command
        want = np.mean([ref.acting(t)[0] for t in ts])
        assert got == pytest.approx(want, abs=2e-4)


def _rates(sc, strategy):
    aut = Automaton(sc, strategy)
    return lambda q, v: aut.plant.joint_rates(q, v)


@pytest.mark.parametrize("strategy", ["ibvs", "hold", "predict"])
def test_a_delay_of_k_frames_is_the_command_shifted_k_frames(paper52, strategy):
    k, T = 3, paper52.frame_period
    sc = paper52.replace(delay_s=k * T)
    r = ebvs_hybrid.simulate(sc, strategy, engine="sampled")
    rates = _rates(sc, strategy)
    acting = [np.zeros(6)] * k + list(r.twist)  # the command of frame j acts in frame j + k
    for j in range(len(r.t) - 1):
        np.testing.assert_array_equal(r.q[j + 1], r.q[j] + T * rates(r.q[j], acting[j]))
    assert r.outcome == "converged"
    assert not np.array_equal(r.q, ebvs_hybrid.simulate(paper52, strategy, engine="sampled").q[: len(r.q)])


def test_half_a_frame_of_delay_averages_two_commands(paper51):
    T = paper51.frame_period
    sc = paper51.replace(delay_s=T / 2)
    r = ebvs_hybrid.simulate(sc, "ibvs", engine="sampled")
    rates = _rates(sc, "ibvs")
    prev = np.zeros(6)
    for j in range(len(r.t) - 1):
        np.testing.assert_allclose(
            r.q[j + 1], r.q[j] + T * rates(r.q[j], 0.5 * (prev + r.twist[j])), rtol=0, atol=1e-13
        )
        prev = r.twist[j]


def test_a_vanishing_delay_is_no_delay(paper51):
    base = ebvs_hybrid.simulate(paper51, "predict", engine="sampled", backend="reference")
    r = ebvs_hybrid.simulate(paper51.replace(delay_s=1e-12), "predict", engine="sampled")
    assert r.outcome == base.outcome and r.images_processed == base.images_processed
    np.testing.assert_allclose(r.q, base.q, rtol=0, atol=1e-9)


@pytest.mark.parametrize("delay", [0.04, 0.1])
def test_both_engines_agree_with_a_delay_on_the_held_commands(paper52, delay):
    sc = paper52.replace(delay_s=delay, processing_s=0.01, image_every=4)
    s = ebvs_hybrid.simulate(sc, "periodic", engine="sampled")
    c = ebvs_hybrid.simulate(sc, "periodic", engine="continuous")
    assert s.outcome == c.outcome == "converged"
    assert abs(s.images_processed - c.images_processed) <= 1 and abs(s.t_final - c.t_final) < 0.1
    with pytest.raises(ModelError, match="timing.delay_s"):
        ebvs_hybrid.simulate(sc, "ibvs", engine="continuous")


def test_delayed_runs_run_on_every_backend_and_the_batch_goes_run_by_run(paper51):
    """The delay is the single-run driver's (its queue of commands), for every backend."""
    sc = paper51.replace(delay_s=0.08)
    ref = ebvs_hybrid.simulate(sc, "hold", engine="sampled", backend="reference")
    fast = ebvs_hybrid.simulate(sc, "hold", engine="sampled", backend="compiled")
    assert (fast.outcome, fast.frames, fast.images_processed) == (ref.outcome, ref.frames, ref.images_processed)
    np.testing.assert_allclose(fast.q, ref.q, rtol=0, atol=1e-9)
    b = ebvs_hybrid.simulate_batch(sc, n=2, seed=3, strategy="hold")
    for i in np.flatnonzero(b.valid):
        r = ebvs_hybrid.simulate(sc.replace(q0=b.q0[i]), "hold", engine="sampled")
        assert b.metrics["t_final"][i] == r.t_final and b.metrics["images_processed"][i] == r.images_processed
