"""The continuous engine's timed stops of a trigger rule (ebvs_hybrid.engines.continuous.image_clock)."""

import numpy as np
import pytest

import ebvs_hybrid
from ebvs_hybrid.engines.continuous.image_clock import image_clock
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.hybrid.automaton import Automaton


def test_only_a_trigger_rule_has_a_clock_and_only_it_may_be_delayed(paper51):
    assert image_clock(Automaton(paper51, "predict")) is None
    with pytest.raises(ModelError, match="timing.delay_s"):
        image_clock(Automaton(paper51.replace(delay_s=0.04), "predict"))
    assert image_clock(Automaton(paper51.replace(delay_s=0.04), "threshold")).queue is not None


def test_the_next_stop_is_the_earliest_of_the_check_and_the_activation(paper51):
    clock = image_clock(Automaton(paper51.replace(image_every=5, processing_s=0.06), "periodic"))
    T = paper51.frame_period
    clock.sampler.imaged(clock.aut, 0, paper51.s_star, np.ones(4), np.zeros(6))  # next check: frame 5
    clock.queue.push(0.06 / T, np.ones(6))  # the image's command acts from 0.06 s
    assert clock.next_stop(0.0, 30.0) == pytest.approx(0.06)
    assert clock.next_stop(0.07, 30.0) == 5 * T and clock.next_stop(0.07, 0.1) == 0.1


def test_the_arc_stops_at_the_image_instants_and_the_activations(paper52):
    sc = paper52.replace(image_every=4, delay_s=0.02)
    r = ebvs_hybrid.simulate(sc, "periodic", engine="continuous")
    T = sc.frame_period
    t_on = r.t[r.mode == "ON"]
    np.testing.assert_allclose(t_on, 4 * T * np.arange(len(t_on)), rtol=0, atol=1e-12)
    # the held twist changes 0.02 s after each image (before the first one acts: at rest)
    change = np.flatnonzero(np.any(np.diff(r.twist, axis=0) != 0, axis=1) & (r.mode[1:] == "OFF_HOLD"))
    first_hold = r.t[1:][change]
    assert np.all(np.abs(r.twist[1]) == 0)
    assert np.any(np.isclose(first_hold, 0.02, atol=1e-12)) and np.any(np.isclose(first_hold, 4 * T + 0.02))
