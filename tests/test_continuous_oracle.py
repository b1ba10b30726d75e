"""The continuous engine's crossings against a brute-force oracle (tests/oracle.py).

The oracle re-integrates every flow segment of the engine's arc from the arc's own jump
states with its own fixed-step RK4 (0.25 ms in OFF modes, where open-loop flows make the
short visits; 1 ms in ON) and lists every sign change of the eight region guards. The
engine's crossings must be the oracle's: same feature, region and direction, times within
1e-4 s. Each arc is checked up to 20 ms after its last crossing (what follows is the
features converging inside their squares).
"""

import numpy as np
import pytest
from oracle import assert_same_crossings, check_arc, segments

import ebvs_hybrid
from ebvs_hybrid.engines.continuous.driver import run_continuous
from ebvs_hybrid.hybrid.automaton import Automaton
from ebvs_hybrid.scenario.perturbation import draw_perturbations

DT_OFF, DT_ON = 2.5e-4, 1e-3


def _until(r, after: float = 0.02) -> float:
    return min(r.t_final, max([c.t for c in r.crossings] + [0.0]) + after)


@pytest.mark.parametrize(
    "name, strategy",
    [
        ("paper-5.1", "hold"),
        ("paper-5.1", "predict"),
        ("paper-5.1", "ibvs"),
        ("paper-5.2", "predict"),
        ("paper-5.2", "hold"),
        ("zeno-edge", "hold"),
    ],
)
def test_shipped_scenarios_cross_where_the_oracle_does(paper_runs, name, strategy):
    sc = ebvs_hybrid.load_scenario(name)
    r = paper_runs.get((name, strategy, "continuous")) or ebvs_hybrid.simulate(sc, strategy=strategy)
    engine, oracle = check_arc(Automaton(sc, strategy), r, dt=DT_OFF, dt_on=DT_ON, t_until=_until(r))
    assert engine, "no crossing to compare"
    assert_same_crossings(engine, oracle)


def _random_starts(name: str, n: int, seed: int):
    """Perturbed starts as a sweep draws them (``joint_sigma_deg`` about ``q0``), those the
    scenario accepts."""
    sc = ebvs_hybrid.load_scenario(name)
    for row in draw_perturbations(sc, n, seed):
        try:
            yield sc.replace(q0=sc.q0 + np.radians(row))
        except ebvs_hybrid.ModelError:
            continue


_STARTS = list(_random_starts("paper-5.1", 4, 7))


@pytest.mark.parametrize("sc", _STARTS, ids=[f"seed7-{i}" for i in range(len(_STARTS))])
def test_random_hold_starts_cross_where_the_oracle_does_in_off(sc):
    # OFF_HOLD is where a feature can dip into a region and out within one step: the oracle
    # checks every OFF segment of the arc.
    r = ebvs_hybrid.simulate(sc, strategy="hold")
    engine, oracle = check_arc(Automaton(sc, "hold"), r, dt=DT_OFF, t_until=_until(r), off_only=True)
    assert_same_crossings(engine, oracle)


# paper-5.1's first start with camera-frame hold and the default dwell: the run in which the
# independent check found the visit that step-end events miss.
FIRST_51 = dict(
    q0=np.radians([13.3791, 29.2001, -12.9575, 69.7261, -13.3051, 79.1201, 59.7273]),
    hold_frame="camera",
    min_dwell=None,
)


def test_the_oracle_sees_the_visit_step_end_events_miss(paper51):
    # Not vacuous: with the scan off (step-end events only, max_step T/2) the engine strides
    # over feature 2's 1.4 ms visit into its square at t = 0.405 s, and the oracle lists it.
    sc = paper51.replace(**FIRST_51, limits=False)  # the ideal arm, where the visit was found
    r = run_continuous(sc, "hold", certify=False)
    engine, oracle = check_arc(Automaton(sc, "hold"), r, dt=DT_OFF, t_until=0.6, off_only=True)
    missed = [c for c in oracle if c[1:] == (2, "square", "in")]
    assert missed and missed[0][0] == pytest.approx(0.40492, abs=1e-4)
    assert not any(c[1:] == (2, "square", "in") for c in engine)


def test_the_replay_rebuilds_the_engines_modes(paper51):
    # The oracle's discrete states are the automaton's own jumps replayed on the recorded
    # crossings: each segment's mode is the one the engine recorded there.
    r = ebvs_hybrid.simulate(paper51, strategy="hold")
    segs = segments(Automaton(paper51, "hold"), r)
    for seg in segs:
        k = int(np.searchsorted(r.t, seg.t0, side="right")) - 1
        assert r.mode[k] == seg.d.mode.value
