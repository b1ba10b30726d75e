"""The automaton's jump rules over arrays of runs (:mod:`ebvs_hybrid.hybrid.jumps`).

Each rule is held against a plain-Python restatement of its contract written here (one
run, one slot at a time): the membership as a Schmitt trigger with a dead zone, the
crossings in slot order with their direction and counter, an event exactly when the
update of a slot flips "some feature is in ON", the detector's decision, the lock and the
Zeno window.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ebvs_hybrid.hybrid import jumps

GUARD = st.floats(-20.0, 20.0, allow_nan=False)
HYST = st.floats(0.0, 10.0)


def schmitt(inside: bool, g: float, eps: float, closed: bool) -> bool:
    """One sample of a Schmitt trigger with thresholds ``±eps``: out → in above ``+eps``,
    in → out below ``-eps`` (``closed``: a guard of exactly ``-eps`` keeps it in)."""
    if inside:
        return g >= -eps if closed else g > -eps
    return g > eps


# ------------------------------------------------------------------- the membership
def test_the_dead_zone_is_half_the_hysteresis_or_the_least_width():
    assert jumps.dead_zone(4.0) == 2.0
    assert jumps.dead_zone(0.0) == jumps.DEAD_ZONE_PX == 1e-9
    assert jumps.dead_zone(0.0, 0.0) == 0.0 and jumps.dead_zone(1e-10, 0.0) == 5e-11


@given(h=HYST, g=st.lists(GUARD, min_size=1, max_size=40), start=st.booleans(), framed=st.booleans())
def test_the_membership_is_a_schmitt_trigger(h, g, start, framed):
    """Sample by sample the rule is the trigger: enter only above ``+ε``, leave only below
    ``-ε`` (``ε = max(h/2, 1e-9)`` on frames, ``h/2`` without the dead zone)."""
    dz = jumps.DEAD_ZONE_PX if framed else 0.0
    eps = max(h / 2, dz)
    member, ref = np.array(start), start
    for x in g:
        member = jumps.update_membership(member, np.array(x), h, dz)
        ref = schmitt(ref, x, eps, closed=framed)
        assert bool(member) == ref


@given(h=st.floats(1e-3, 10.0), frac=st.lists(st.floats(-1.0, 1.0), min_size=1, max_size=40), start=st.booleans())
def test_no_chatter_inside_the_hysteresis_band(h, frac, start):
    """A guard that wanders anywhere inside ``[-h/2, h/2]`` never changes the membership."""
    member = np.array(start)
    for f in frac:
        member = jumps.update_membership(member, np.array(f * h / 2), h)
        assert bool(member) == start


@given(h=HYST, g=st.lists(GUARD, min_size=2, max_size=40), start=st.booleans())
def test_every_flip_crosses_the_whole_band(h, g, start):
    """Enter only from above ``+h/2``, leave only from below ``-h/2``: two flips in a row
    need a swing of more than ``h`` between them (no chatter, whatever the sequence)."""
    eps = jumps.dead_zone(h)
    member = start
    for x in g:
        new = bool(jumps.update_membership(np.array(member), np.array(x), h))
        if new and not member:
            assert x > eps
        if member and not new:
            assert x < -eps
        member = new


def test_the_membership_dead_zone():
    """A guard within ±max(h/2, 1e-9) of zero changes nothing (noise cannot decide a frame);
    beyond it the Schmitt trigger switches."""
    for h in (0.0, 1e-10):
        eps = max(h / 2, 1e-9)
        g = np.array([-2 * eps, -eps, -0.5 * eps, 0.0, 0.5 * eps, eps, 2 * eps])
        assert jumps.update_membership(np.ones(7, bool), g, h).tolist() == [False, True, True, True, True, True, True]
        assert jumps.update_membership(np.zeros(7, bool), g, h).tolist() == [False] * 6 + [True]
        # without the dead zone (the continuous engine's roots) the sign decides
        assert jumps.update_membership(np.zeros(7, bool), g, h, 0.0).tolist() == [False] * 4 + [True] * 3


def test_nan_guards_leave_and_shapes_broadcast():
    member = np.array([[True, False], [True, True]])
    g = np.array([[np.nan, np.nan], [5.0, -5.0]])
    for dz in (jumps.DEAD_ZONE_PX, 0.0):
        assert jumps.update_membership(member, g, 1.0, dz).tolist() == [[False, False], [True, False]]
    # one guard sample for many runs (membership (2N, m), guards (2N, 1))
    out = jumps.update_membership(np.zeros((4, 3), bool), np.array([[1.0], [-1.0], [0.2], [0.0]]), 0.5)
    assert out.shape == (4, 3) and out[:, 0].tolist() == [True, False, False, False]


# ------------------------------------------------------------------- the crossings
def slot_by_slot(old, new, j, mode, is_locked, off_code):
    """The contract of :func:`jumps.plan_jumps` for one run (column), one slot at a time."""
    member = old.copy()
    crossings = []
    for s in range(len(old)):
        if old[s] == new[s]:
            continue
        before = bool(member.any())
        member[s] = new[s]
        j += 1
        crossings.append((s, j, bool(new[s]), before != bool(member.any())))
    if is_locked:
        target = mode
    elif off_code is None or new.any():
        target = jumps.ON
    else:
        target = off_code
    switched = target != mode
    alone = switched and not crossings
    return crossings, j + alone, target, switched, len(crossings) + alone


@st.composite
def jump_cases(draw):
    P = 2 * draw(st.integers(1, 6))  # up to 12 slots: the table (≤ 8) and the direct path
    m = draw(st.integers(1, 5))
    old = draw(arrays(bool, (P, m)))
    flips = draw(arrays(bool, (P, m), elements=st.sampled_from([False, False, True])))
    j = draw(arrays(np.int64, m, elements=st.integers(0, 50)))
    mode = draw(arrays(np.int8, m, elements=st.sampled_from([0, 1, 2, 3])))
    is_locked = draw(arrays(bool, m))
    off_code = draw(st.sampled_from([None, jumps.HOLD, jumps.PREDICT, jumps.ODOMETRY]))
    return old, old ^ flips, j, mode, is_locked, off_code


@given(case=jump_cases())
def test_plan_jumps_is_the_slot_by_slot_update(case):
    """Crossings in slot order then column order, each with its counter, its direction
    (into: the new membership) and an event iff it flipped "some feature is in ON"; the
    detector keeps the mode when locked, else ON iff some feature is in ON (or no OFF mode);
    a switch without a crossing is one jump."""
    old, new, j, mode, is_locked, off_code = case
    plan = jumps.plan_jumps(old, new, j, mode, is_locked, off_code)
    got = {}
    for s, c, cj, into, ev in zip(plan.slots, plan.cols, plan.cross_j, plan.into, plan.event):
        got.setdefault(int(c), []).append((int(s), int(cj), bool(into), bool(ev)))
    order = list(zip(plan.slots.tolist(), plan.cols.tolist()))
    assert order == sorted(order)  # slot order, then column order
    for c in range(old.shape[1]):
        crossings, j_after, target, switched, count = slot_by_slot(
            old[:, c], new[:, c], int(j[c]), int(mode[c]), bool(is_locked[c]), off_code
        )
        assert got.get(c, []) == crossings
        assert (plan.j[c], plan.mode[c], plan.switched[c], plan.count[c]) == (j_after, target, switched, count)
    # the events are event_slots where the membership changed
    assert np.array_equal(plan.event, jumps.event_slots(old, new)[plan.slots, plan.cols])


def test_two_features_leaving_at_once_make_one_event_at_the_last():
    """Feature 1 leaves its band and feature 2 its square at the same instant: two crossings,
    j + 1 and j + 2; only the second empties ON (the event); the detector goes OFF."""
    old = np.zeros((4, 1), bool)
    old[0, 0] = old[3, 0] = True
    plan = jumps.plan_jumps(old, np.zeros((4, 1), bool), [7], [jumps.ON], [False], jumps.HOLD)
    assert plan.slots.tolist() == [0, 3] and plan.cross_j.tolist() == [8, 9]
    assert plan.into.tolist() == [False, False] and plan.event.tolist() == [False, True]
    assert (plan.j[0], plan.mode[0], plan.switched[0], plan.count[0]) == (9, jumps.HOLD, True, 2)


def test_the_end_of_a_lock_is_a_jump_without_a_crossing():
    empty = np.zeros((4, 1), bool)
    plan = jumps.plan_jumps(empty, empty, [3], [jumps.ON], [False], jumps.PREDICT)
    assert plan.slots.size == 0 and (plan.j[0], plan.mode[0], plan.count[0]) == (4, jumps.PREDICT, 1)
    held = jumps.plan_jumps(empty, empty, [3], [jumps.ON], [True], jumps.PREDICT)
    assert (held.j[0], held.mode[0], held.switched[0], held.count[0]) == (3, jumps.ON, False, 0)
    ibvs = jumps.plan_jumps(empty, empty, [3], [jumps.ON], [False], None)  # no OFF mode: stays ON
    assert (ibvs.mode[0], ibvs.count[0]) == (jumps.ON, 0)


def test_target_modes():
    member = np.array([[False, True, False], [False, False, False]])
    assert jumps.target_modes(member, jumps.ODOMETRY).tolist() == [3, 0, 3]
    assert jumps.target_modes(member, None).tolist() == [0, 0, 0]
    assert jumps.MODE_CODES[jumps.ON] == "ON" and jumps.MODE_CODES[jumps.HOLD] == "OFF_HOLD"


# ------------------------------------------------------------------- lock, resume, Zeno
@pytest.mark.parametrize("until", [0.0, 0.04, 1.0, 123.456])
def test_the_lock_ends_at_locked_until(until):
    """Locked strictly before ``locked_until``; the frame at ``locked_until`` (computed
    with rounding, ``k T`` against ``t_switch + dwell``) is free."""
    assert not jumps.locked(until, until) and not jumps.locked(until + 1e-3, until)
    if until > 0:
        assert jumps.locked(0.999 * until, until)
        assert not jumps.locked(np.nextafter(until, 0.0), until)  # an ulp short is free
    t = np.array([0.0, until, until + 1.0])
    assert jumps.locked(t, np.full(3, until)).tolist() == [until > 0, False, False]


def test_resumed_is_a_zero_length_on_visit_after_the_first_frame():
    assert jumps.resumed(jumps.ON, 0.5, 0.5, 3)
    assert not jumps.resumed(jumps.ON, 0.5, 0.4, 3)  # the ON visit lasted
    assert not jumps.resumed(jumps.ON, 0.0, 0.0, 0)  # the first frame
    assert not jumps.resumed(jumps.HOLD, 0.5, 0.5, 3)
    r = jumps.resumed(np.array([0, 0, 1]), 0.5, np.array([0.5, 0.2, 0.5]), np.array([1, 1, 1]))
    assert r.tolist() == [True, False, False]


@given(
    frames=st.lists(st.lists(st.integers(0, 3), min_size=3, max_size=3), min_size=1, max_size=40),
    k=st.integers(2, 8),
    window=st.floats(0.01, 0.5),
    ring_max=st.sampled_from([64, 2]),
)
def test_zeno_counter_is_the_definition(frames, k, window, ring_max):
    """At each frame the columns that jumped and whose last ``k`` jumps fall within
    ``window`` (``is_zeno`` on each run's own jump times), in the ring and in the lists."""
    from ebvs_hybrid.hybrid.automaton import is_zeno

    T = 0.04
    zc = jumps.ZenoCounter(3, k, window, T, ring_max=ring_max)
    times: list[list[float]] = [[], [], []]
    for f, counts in enumerate(frames):
        cols = [c for c in range(3) if counts[c]]
        if not cols:
            continue
        for c in cols:
            times[c] += [f * T] * counts[c]
        got = zc.add(f, np.array(cols), np.array([counts[c] for c in cols]))
        assert sorted(np.asarray(got).tolist()) == [c for c in cols if is_zeno(times[c], k, window)]


def test_zeno_counter_take_keeps_the_runs_still_active():
    for ring_max in (64, 1):
        zc = jumps.ZenoCounter(3, 2, 0.1, 0.04, ring_max=ring_max)
        zc.add(0, np.array([0, 2]), np.array([1, 1]))
        zc.take(np.array([2]))  # column 2 becomes column 0
        assert zc.add(1, np.array([0]), np.array([1])).tolist() == [0]
