"""The drivers of one run: ``run_continuous`` (:mod:`ebvs_hybrid.engines.continuous.driver`)
and ``run_sampled`` (:mod:`ebvs_hybrid.engines.sampled.driver`).

Whatever the scenario and strategy, a run's record is a hybrid arc whose structure is
checked here from the arc alone, with the automaton's own functions re-evaluated at its
samples:

- ``t`` starts at 0, never decreases and ends at ``t_final``; the sampled engine's samples
  are its frames ``t_k = k T``; the continuous engine jumps only between two samples at
  the same ``t``;
- ``j`` starts at 0 and advances by one at each crossing (and by one at a switch without
  a crossing: the end of a detector lock); the crossings of one jump share its time;
- the mode changes only at a jump; each crossing's direction is the membership's flip and
  its event flag says whether "some feature is in ON" flipped;
- the run ends at the *first* terminal condition: no sample before the end is within the
  tolerance or past a fault, and a Zeno run's jumps accumulate for the first time at its end.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import FIRST_51_Q0_DEG, ZENO_EDGE_IDEAL_Q0_DEG

from ebvs_hybrid import load_scenario
from ebvs_hybrid.analysis.sweep import draw_perturbations
from ebvs_hybrid.engines.continuous.driver import run_continuous
from ebvs_hybrid.engines.sampled.driver import run_sampled
from ebvs_hybrid.hybrid.automaton import Automaton, is_zeno
from ebvs_hybrid.hybrid.regions import REGION_NAMES

ENGINES = {"continuous": run_continuous, "sampled": run_sampled}


def case(name):
    """``(scenario, strategy)`` of the runs checked here."""
    if name == "paper-5.1 camera hold, left image":  # on the ideal arm (under the limits it converges)
        sc = load_scenario("paper-5.1").replace(hold_frame="camera", limits=False)
        q0 = np.radians(FIRST_51_Q0_DEG) + np.radians(draw_perturbations(sc, 60, 0, 5)[3])
        return sc.replace(q0=q0), "hold"
    if name == "zeno-edge, no dwell":  # its start before the speed limits, on the ideal arm
        z = load_scenario("zeno-edge").replace(q0=np.radians(ZENO_EDGE_IDEAL_Q0_DEG), limits=False)
        return z.replace(min_dwell=0.0, zeno_jumps=2, zeno_window=0.05, t_max=3.0), "hold"
    if name == "paper-5.1 timeout":
        return load_scenario("paper-5.1").replace(t_max=1.0), "predict"
    scenario, strategy = name.split(" ")
    return load_scenario(scenario), strategy


CASES = [
    "paper-5.1 hold",
    "paper-5.1 predict",
    "paper-5.2 ibvs",
    "paper-5.2 odometry",
    "zeno-edge hold",
    "zeno-edge, no dwell",
    "paper-5.1 timeout",
    "paper-5.1 camera hold, left image",
]


def assert_time_and_jumps(r, sc, engine):
    t, j = np.asarray(r.t), np.asarray(r.j)
    assert t[0] == 0.0 and j[0] == 0 and t[-1] == pytest.approx(r.t_final, abs=1e-12)
    assert np.all(np.diff(t) >= 0) and np.all(np.diff(j) >= 0)
    if engine == "sampled":
        np.testing.assert_allclose(t, np.arange(len(t)) * sc.frame_period, rtol=0, atol=1e-12)
        assert r.frames == len(t)
    else:
        jumped = np.flatnonzero(np.diff(j))
        assert np.all(t[jumped + 1] == t[jumped]), "a jump between samples at different times"
    cj = [c.j for c in r.crossings]
    assert cj == sorted(set(cj)) and all(0 < x <= j[-1] for x in cj)
    for k in np.flatnonzero(np.diff(j)):
        at = [c for c in r.crossings if j[k] < c.j <= j[k + 1]]
        assert all(c.t == pytest.approx(t[k + 1], abs=1e-12) for c in at)
        step = j[k + 1] - j[k]
        # one per crossing, or one for a switch without a crossing (the end of a lock)
        assert step == len(at) or (step == 1 and not at and r.mode[k + 1] != r.mode[k]), (k, step, len(at))
    switched = np.flatnonzero(r.mode[1:] != r.mode[:-1])
    assert np.all(j[switched + 1] > j[switched]), "a mode switch without a jump"


def assert_crossings_replay(r, aut):
    """Each crossing flips its slot of the membership (direction) and is an event iff it
    flips "some feature is in ON", from the membership of the first sample."""
    member = aut.initial_state(aut.plant.observe(r.q[0])).member.copy()
    for c in r.crossings:
        slot = (c.feature - 1, REGION_NAMES.index(c.region))
        assert member[slot] == (c.direction == "out"), c
        before = bool(member.any())
        member[slot] = c.direction == "in"
        assert c.event == (before != bool(member.any())), c


def assert_first_terminal_condition(r, sc, aut, engine):
    """No sample before the end (the continuous engine: more than 1e-6 s before it, its
    last sample may sit a hair past the root) is converged or past a fault; the outcome
    is the one that holds at the end."""
    tol = 0.0 if engine == "sampled" else 1e-6
    early = np.flatnonzero(np.asarray(r.t) < r.t_final - (1e-6 if engine == "continuous" else 0.5 * sc.frame_period))
    for k in early:
        obs = aut.plant.observe(r.q[k], r.t[k])
        assert aut.convergence_margin(obs) <= tol, (k, r.t[k], "converged before the end")
        assert np.all(aut.fault_margins(r.q[k], obs) >= -tol), (k, r.t[k], "past a fault before the end")
    if r.outcome == "converged":
        assert r.metrics["final_error_px"] < sc.tolerance_px + tol
    if r.outcome in ("timeout", "local_minimum"):
        assert r.t_final == pytest.approx(sc.t_max)
    jump_times = [float(r.t[k + 1]) for k in np.flatnonzero(np.diff(r.j)) for _ in range(r.j[k + 1] - r.j[k])]
    zeno_at = [n for n in range(1, len(jump_times) + 1) if is_zeno(jump_times[:n], sc.zeno_jumps, sc.zeno_window)]
    if r.outcome == "zeno":
        assert zeno_at and jump_times[zeno_at[0] - 1] == pytest.approx(r.t_final, abs=1e-12)
    else:
        assert not zeno_at


@pytest.mark.parametrize("engine", list(ENGINES))
@pytest.mark.parametrize("name", CASES)
def test_every_run_is_a_hybrid_arc_that_ends_at_its_first_terminal_condition(name, engine):
    sc, strategy = case(name)
    r = ENGINES[engine](sc, strategy)
    aut = Automaton(sc, strategy)
    assert_time_and_jumps(r, sc, engine)
    assert_crossings_replay(r, aut)
    assert_first_terminal_condition(r, sc, aut, engine)


def test_the_cases_end_in_different_ways():
    """The runs above cover convergence, a timeout, Zeno and a fault (on the sampled engine)."""
    outcomes = {run_sampled(*case(name)).outcome for name in CASES}
    assert {"converged", "timeout", "zeno", "feature_left_image"} <= outcomes
