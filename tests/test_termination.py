"""The terminal set and its one priority order (:mod:`ebvs_hybrid.hybrid.termination`).

- the order on hand-built states where several conditions hold at once;
- the array form, the scalar form, a driver's two stages and a naive reading of
  :data:`ORDER` agree on random states (hypothesis over margin vectors with NaN, zeros and
  signed values);
- the call sites (the sampled engine's loop over arrays of runs, its single run, the
  continuous engine's reference and compiled models) end the same states alike: starts that
  are already terminal (several faults at once, NaN joints) end at ``t = 0`` with the outcome
  of the naive order on the margins measured there;
- the engines end the same random starts of paper-5.1 alike (the sampled engine at 4 ms
  frames: at 40 ms its zero-order hold drives some hold runs elsewhere);
- a run's retreat depth is that of its own start on both engines (the continuous engine
  used the scenario's start for a ``q0`` given apart: two engines ended the same start
  differently).
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import random_starts
from hypothesis import given, settings
from hypothesis import strategies as st

import ebvs_hybrid
from ebvs_hybrid import Outcome, load_scenario
from ebvs_hybrid.engines.sampled.backends import select_backend
from ebvs_hybrid.engines.sampled.driver import run_sampled
from ebvs_hybrid.engines.sampled.frame_loop import FrameLoop
from ebvs_hybrid.engines.sampled.records import MetricsRecord
from ebvs_hybrid.hybrid import automaton
from ebvs_hybrid.hybrid.automaton import Automaton
from ebvs_hybrid.hybrid.termination import (
    CODES,
    EXTRAS,
    FAULTS,
    ORDER,
    OUTCOMES,
    V_LOCAL_MIN,
    terminal,
    terminal_codes,
)

NO_FAULT = [1.0] * len(FAULTS)


def naive(margins, conv, finite, vvs_failed, zeno, t, t_max, v_norm):
    """The module docstring read literally: the first outcome of ORDER whose condition holds."""
    holds = {
        Outcome.NON_FINITE: not finite,
        Outcome.VVS_FAILURE: vvs_failed,
        Outcome.ZENO: zeno,
        **{f: bool(m < 0) for f, m in zip(FAULTS, margins)},
        Outcome.CONVERGED: bool(conv > 0),
        Outcome.LOCAL_MINIMUM: t >= t_max and v_norm < V_LOCAL_MIN,
        Outcome.TIMEOUT: t >= t_max,
    }
    return next((o for o in ORDER if holds[o]), None)


def test_the_order_lists_every_outcome_once_and_the_extras_are_the_faults():
    assert sorted(ORDER) == sorted(Outcome) and len(set(ORDER)) == len(ORDER)
    assert ORDER[:3] == (Outcome.NON_FINITE, Outcome.VVS_FAILURE, Outcome.ZENO)
    assert ORDER[3:8] == FAULTS and (Outcome.CONVERGED, *FAULTS) == EXTRAS
    assert all(OUTCOMES[CODES[o]] is o for o in Outcome) and OUTCOMES[0] is None


ALL_AT_ONCE = dict(margins=[-1.0] * 5, conv=1.0, finite=False, vvs_failed=True, zeno=True, t=5.0, t_max=4.0, v_norm=0.0)


@pytest.mark.parametrize(
    "drop, expected",
    [
        ((), Outcome.NON_FINITE),
        (("finite",), Outcome.VVS_FAILURE),
        (("finite", "vvs_failed"), Outcome.ZENO),
        (("finite", "vvs_failed", "zeno"), Outcome.BEHIND_CAMERA),
        (("finite", "vvs_failed", "zeno", "margins"), Outcome.CONVERGED),
        (("finite", "vvs_failed", "zeno", "margins", "conv"), Outcome.LOCAL_MINIMUM),
        (("finite", "vvs_failed", "zeno", "margins", "conv", "v_norm"), Outcome.TIMEOUT),
        (("finite", "vvs_failed", "zeno", "margins", "conv", "v_norm", "t"), None),
    ],
)
def test_each_condition_outranks_every_later_one(drop, expected):
    """Every condition holds, then the highest is taken away, one after another."""
    kw = dict(ALL_AT_ONCE)
    neutral = dict(margins=NO_FAULT, conv=-1.0, finite=True, vvs_failed=False, zeno=False, t=3.0, v_norm=1.0)
    kw.update({k: neutral[k] for k in drop})
    assert terminal(**kw) is expected


@pytest.mark.parametrize("i", range(len(FAULTS)))
def test_a_fault_outranks_the_later_faults_and_convergence(i):
    margins = [1.0] * i + [-1e-12] * (len(FAULTS) - i)  # this fault and every later one
    assert terminal(margins, conv=3.0) is FAULTS[i]
    assert terminal(margins, conv=3.0, t=4.0, t_max=4.0, v_norm=0.0) is FAULTS[i]


def test_nan_is_no_verdict_and_zero_is_not_past():
    assert terminal([np.nan] * 5, conv=np.nan) is None
    assert terminal([0.0, -0.0, 0.0, 0.0, 0.0], conv=0.0) is None
    assert terminal([np.nan, np.nan, -1.0, np.nan, np.nan], conv=1.0) is Outcome.JOINT_LIMIT
    assert terminal(conv=-1.0, t=4.0, t_max=4.0, v_norm=np.nan) is Outcome.TIMEOUT
    assert terminal(conv=-1.0, t=4.0, t_max=4.0, v_norm=V_LOCAL_MIN) is Outcome.TIMEOUT


VALUES = st.sampled_from([-1.0, -1e-300, -0.0, 0.0, 1e-300, 0.5, np.nan, np.inf, -np.inf])
STATE = st.tuples(
    st.lists(VALUES, min_size=5, max_size=5),
    VALUES,
    st.booleans(),
    st.booleans(),
    st.booleans(),
    st.sampled_from([0.0, 3.96, 4.0, 4.04]),
    st.sampled_from([0.0, 5e-5, 1e-4, 1.0, np.nan]),
)


@settings(max_examples=300, deadline=None)
@given(st.lists(STATE, min_size=1, max_size=12))
def test_the_array_form_the_scalar_form_the_stages_and_the_naive_order_agree(states):
    """One state or many, one call or a driver's two stages (faults before the image,
    convergence and the clock after): the same verdict."""
    t_max = 4.0
    margins = np.array([s[0] for s in states]).T  # (5, A)
    conv, finite, vvs, zeno, t, v = (np.array([s[i] for s in states]) for i in range(1, 7))
    codes = terminal_codes(margins, conv, finite, vvs, zeno, t, t_max, v)
    stage1 = terminal_codes(margins, finite=finite, vvs_failed=vvs, zeno=zeno)
    staged = np.where(stage1 == 0, terminal_codes(conv=conv, t=t, t_max=t_max, v_norm=v), stage1)
    assert codes.shape == (len(states),) and np.array_equal(codes, staged)
    for c, (m, cv, fin, vf, z, tt, vn) in enumerate(states):
        expected = naive(m, cv, fin, vf, z, tt, t_max, vn)
        assert OUTCOMES[int(codes[c])] is expected
        assert terminal(m, cv, fin, vf, z, tt, t_max, vn) is expected
        first = terminal(m, finite=fin, vvs_failed=vf, zeno=z)
        assert (first or terminal(conv=cv, t=tt, t_max=t_max, v_norm=vn)) is expected


# ----------------------------------------------------------------- the call sites, on real states
SC = load_scenario("paper-5.1")


def _measured(aut, q) -> Outcome | None:
    """The naive order on the margins measured at ``q`` (t = 0)."""
    obs = aut.plant.observe(q)
    finite = bool(np.all(np.isfinite(q)) and np.all(np.isfinite(obs.P_c)))
    if not finite:
        return Outcome.NON_FINITE
    return naive(aut.fault_margins(q, obs), aut.convergence_margin(obs), True, False, False, 0.0, 1.0, 1.0)


JOINT = st.sampled_from(["near", "past_low", "past_high", "turned", "nan"])


@st.composite
def terminal_starts(draw):
    """Starts near paper-5.1's, some joints past a limit or turned far (the image lost), a
    few NaN: most are terminal at once, several at a time."""
    lo, hi = SC.robot.qlim
    q = SC.q0.copy()
    for i in range(q.size):
        kind = draw(JOINT)
        off = draw(st.floats(0.001, 0.3))
        if kind == "near":
            q[i] += draw(st.floats(-0.05, 0.05))
        elif kind == "past_low":
            q[i] = lo[i] - off
        elif kind == "past_high":
            q[i] = hi[i] + off
        elif kind == "turned":
            q[i] += draw(st.sampled_from([-1.0, 1.0])) * (0.5 + 3 * off)
        elif draw(st.integers(0, 5)) == 0:
            q[i] = np.nan
    return q


def _frame_loop(aut, backend, q0s):
    cls = select_backend(backend, aut.scenario, aut.strategy)
    K = int(np.ceil(aut.scenario.t_max / aut.scenario.frame_period)) + 1
    rec = MetricsRecord(len(q0s), K, aut.scenario.s_star.shape[1])
    return FrameLoop(aut, cls, np.asarray(q0s), rec).run()


@settings(max_examples=20, deadline=None)
@given(st.lists(terminal_starts(), min_size=4, max_size=8))
def test_every_call_site_ends_a_terminal_start_alike(q0s):
    """The loop over arrays of runs, the single run and both continuous models end each
    terminal start at t = 0 with the naive order's outcome of its measured margins."""
    aut = Automaton(SC, "hold")
    expected = [_measured(aut, q) for q in q0s]
    starts = [q for q, o in zip(q0s, expected) if o is not None]  # a start that is not terminal runs on
    expected = [o for o in expected if o is not None]
    if not starts:
        return
    rec = _frame_loop(Automaton(SC, "hold"), "compiled", starts)
    assert [OUTCOMES[int(c)] for c in rec.code] == expected and set(rec.frames.tolist()) == {1}
    for q, o in zip(starts, expected):
        assert Automaton(SC, "hold").terminal(q, aut.plant.observe(q)) is o
        single = run_sampled(SC, "hold", q0=q, backend="compiled")
        assert (single.outcome, single.t_final) == (o.value, 0.0)
        for backend in ("compiled", "reference"):
            r = ebvs_hybrid.simulate(SC, strategy="hold", engine="continuous", q0=q, backend=backend)
            assert (r.outcome, r.t_final) == (o.value, 0.0), backend


def test_the_terminal_starts_hold_several_faults_at_once():
    """The strategy above reaches states where more than one condition holds."""
    aut = Automaton(SC, "hold")
    lo, hi = SC.robot.qlim
    q = SC.q0.copy()
    q[0] = hi[0] + 0.3  # past joint 1's limit, and the features leave the image
    obs = aut.plant.observe(q)
    neg = aut.fault_margins(q, obs) < 0
    assert neg[FAULTS.index(Outcome.LEFT_IMAGE)] and neg[FAULTS.index(Outcome.JOINT_LIMIT)]
    assert aut.terminal(q, obs) is Outcome.LEFT_IMAGE


# --------------------------------------------------------------- the engines on random starts
def test_the_engines_end_random_starts_alike():
    """30 random starts of paper-5.1 (hold, three times the scenario's spread): where both
    runs end by a fault or converge, the same outcome; some of each."""
    done = {Outcome.CONVERGED.value, *(f.value for f in FAULTS)}
    pairs = []
    for sc in random_starts("paper-5.1", 30, scale=3.0):
        sc = sc.replace(limits=False)  # the ideal arm, where these starts were chosen
        c = ebvs_hybrid.simulate(sc, engine="continuous").outcome
        s = ebvs_hybrid.simulate(sc.with_frame_period(0.004), engine="sampled").outcome
        if c in done and s in done:
            pairs.append((c, s))
    assert len(pairs) >= 25
    assert [c for c, _ in pairs] == [s for _, s in pairs]
    assert {c for c, _ in pairs} - {Outcome.CONVERGED.value}, "no start ended by a fault"
    assert Outcome.CONVERGED.value in {c for c, _ in pairs}


def test_a_run_given_its_own_start_retreats_from_that_start_on_both_engines(monkeypatch):
    """The retreat depth is ``RETREAT_FACTOR · max(Z*, max Z0)`` of the run's first image.
    With the factor 1 a start farther than the scenario's is past the scenario's depth:
    measured from its own start, it is not a retreat at t = 0 (the continuous engine used to
    take the scenario's start for a ``q0`` given apart, and ended it at once)."""
    monkeypatch.setattr(automaton, "RETREAT_FACTOR", 1.0)
    q0 = random_starts("paper-5.1", 1)[0].q0
    aut = Automaton(SC, "hold")
    Z_run, Z_sc = aut.plant.observe(q0).Z, aut.plant.observe(SC.q0).Z
    assert max(SC.Z_star, Z_sc.max()) < Z_run.mean() < Z_run.max()  # the case
    runs = {
        (engine, backend): ebvs_hybrid.simulate(SC, strategy="hold", engine=engine, q0=q0, backend=backend)
        for engine in ("sampled", "continuous")
        for backend in ("compiled", "reference")
    }
    assert {r.outcome for r in runs.values()} == {Outcome.CAMERA_RETREAT.value}
    t = {k: r.t_final for k, r in runs.items()}
    for backend in ("compiled", "reference"):  # the frame that sees it follows the located instant
        assert 0 < t["continuous", backend] <= t["sampled", backend] < t["continuous", backend] + SC.frame_period, t


def test_a_lock_end_jump_that_crosses_counts_towards_zeno_on_the_continuous_engine():
    """The sampled engine counts every crossing of a frame towards Zeno, at a lock's end too;
    the continuous engine's lock-end jump (a membership that disagrees with the guards when
    the lock ends) now does as well (it used to skip the test there)."""
    from ebvs_hybrid.engines.continuous.backends import select_model
    from ebvs_hybrid.engines.continuous.driver import _Arc

    sc = SC.replace(zeno_jumps=3)
    aut = Automaton(sc, "hold")
    model = select_model("reference", aut)
    arc = _Arc(aut, model, None, {})
    q, t = sc.q0.copy(), 1.0
    obs = aut.plant.observe(q, t)
    d = aut.initial_state(obs)
    d = aut.record_image(d, obs, aut.twist(d, t, obs)).replace(member=~d.member, locked_until=t, j=4)
    model.set_state(d)
    arc.jump_times = [t - 1e-3]
    d2, t2, outcome, verdicts = arc.after(d, t, q, [])
    assert outcome is None and d2.j > d.j + 1 and verdicts == {"zeno": True}
    assert model.done_at(t2, q, **verdicts) is Outcome.ZENO
