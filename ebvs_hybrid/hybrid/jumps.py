"""The automaton's jump rules, written once over arrays of runs.

:meth:`Automaton.jump <ebvs_hybrid.hybrid.automaton.Automaton.jump>` is the case of one run; the
sampled engine's driver (:mod:`ebvs_hybrid.engines.sampled.frame_loop`) applies the same functions
to every run of a batch at once. Memberships are ``(2N, m)`` booleans, one column per run,
slot ``2 i + r`` for feature ``i`` (0-based) and region ``r`` (``0`` band, ``1`` square: the
order of :data:`~ebvs_hybrid.hybrid.regions.REGION_NAMES`). Modes are the integer codes of
:data:`MODE_CODES` (``0`` ON, ``1`` OFF_HOLD, ``2`` OFF_PREDICT, ``3`` OFF_ODOMETRY).

1. **Membership** (:func:`update_membership`): a Schmitt trigger on each guard sample with a
   dead zone ``ε = max(h/2, 1e-9)`` px (``h`` the hysteresis) in the sampled engine: a feature
   enters a region only when its guard exceeds ``+ε`` and leaves it only when the guard falls
   below ``-ε``. Two evaluations of the same frame that differ by float noise (a guard of
   ``±1e-13`` on a boundary) decide alike. (The continuous engine locates each crossing at
   its root and uses the thresholds ``±h/2`` alone.)
2. **Crossings** (:func:`plan_jumps`): every slot whose membership changed, in slot order;
   each advances the jump counter ``j`` by one and is an *event* when it flipped "some feature
   is in ON" (on the membership updated slot by slot).
3. **Detector**: locked (:func:`locked`: the first frame, a dwell after a switch) it keeps the
   mode; free, the mode is ON when some feature is in ON or the strategy has no OFF mode,
   else the strategy's OFF mode.
4. A switch without a crossing (the end of a lock) is a jump too; a switch locks the detector
   for the dwell (the caller sets ``locked_until = t + dwell``) and applies the reset of the
   new mode (:meth:`Automaton.enter`). An ON visit of zero length (:func:`resumed`) resumes
   the OFF mode it interrupted.
5. **Zeno** (:class:`ZenoCounter`): the last ``k`` jumps within ``window`` seconds.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ebvs_hybrid.jit.ops import NUMPY

__all__ = [
    "MODE_CODES",
    "ON",
    "HOLD",
    "PREDICT",
    "ODOMETRY",
    "DEAD_ZONE_PX",
    "dead_zone",
    "update_membership",
    "schmitt",
    "lock_threshold",
    "locked",
    "target_modes",
    "JumpPlan",
    "event_slots",
    "plan_jumps",
    "resumed",
    "ZenoCounter",
]

MODE_CODES = ("ON", "OFF_HOLD", "OFF_PREDICT", "OFF_ODOMETRY")
ON, HOLD, PREDICT, ODOMETRY = range(4)
DEAD_ZONE_PX = 1e-9  # least half-width of the membership's dead zone
LOCK_EPS = 1e-12  # a lock ends at locked_until (1 - 1e-12): the frame at t = locked_until is free


def dead_zone(hysteresis_px: float, dead_zone_px: float = DEAD_ZONE_PX) -> float:
    """``ε = max(h/2, dead_zone_px)``: the guard must exceed ``+ε`` to enter, fall below ``-ε`` to leave."""
    return max(0.5 * float(hysteresis_px), float(dead_zone_px))


def update_membership(member, guards, hysteresis_px: float, dead_zone_px: float = DEAD_ZONE_PX):
    """The membership after a guard sample (any shapes that broadcast; NaN guards leave).

    With a dead zone (the sampled engine's frames): in when the guard exceeds ``+ε``, out
    when it falls below ``-ε``, unchanged between, ``ε = max(h/2, dead_zone_px)``. With
    ``dead_zone_px = 0`` and no hysteresis (the continuous engine, which locates each
    crossing at its root) a feature is in exactly where its guard is > 0."""
    eps = dead_zone(hysteresis_px, dead_zone_px)
    if dead_zone_px <= 0:  # the continuous engine's: in above +h/2, out at -h/2
        return np.where(member, guards > -eps, guards > eps)
    return schmitt(NUMPY, member, guards, eps)


def schmitt(ops, member, guard, eps):
    """The membership rule with a dead zone ``ε`` (the one definition of every engine's
    frames): in when the guard exceeds ``+ε``, out when it falls below ``-ε``, unchanged
    between (scalars, arrays or CasADi expressions).

    >>> [bool(schmitt(NUMPY, m, 0.0, 1e-9)) for m in (True, False)]
    [True, False]
    """
    return ops.where(member, guard >= -eps, guard > eps)


def lock_threshold(locked_until):
    """The time from which the detector is free (floats or arrays)."""
    return locked_until * (1 - LOCK_EPS)


def locked(t, locked_until):
    """The detector is locked at ``t`` (the first frame, or a dwell after a switch)."""
    return t < lock_threshold(locked_until)


def target_modes(member, off_code):
    """The free detector's decision per column of ``member`` ``(2N, m)``: ON (0) when some
    feature is in ON or there is no OFF mode (``off_code`` None), else ``off_code``."""
    if off_code is None:
        return np.zeros(member.shape[1], np.int8)
    return np.where(np.logical_or.reduce(member, axis=0), np.int8(ON), np.int8(off_code))


@dataclass
class JumpPlan:
    """The jumps of ``m`` runs at one instant (column ``c`` of every array is run ``c``).

    The crossings, in slot order then column order: ``slots``, ``cols`` (the run's column),
    ``j`` (its jump counter after the crossing), ``into`` (the direction, True: in) and
    ``event``. ``j`` is each run's counter after the jump, ``mode`` its mode, ``switched``
    whether the mode changed and ``count`` how many jumps the run made (its crossings, or one
    for a switch without crossing)."""

    slots: np.ndarray
    cols: np.ndarray
    cross_j: np.ndarray
    into: np.ndarray
    event: np.ndarray
    j: np.ndarray
    mode: np.ndarray
    switched: np.ndarray
    count: np.ndarray


def event_slots(old, new):
    """``(P, m)`` booleans: the update of slot ``s`` of column ``c`` flips "some feature is in
    ON" (meaningful where ``old != new``). The slots are updated one by one in slot order:
    before slot ``s`` is updated the membership is ``new`` below ``s`` and ``old`` from ``s``
    on, so "some feature is in ON" before and after are prefix and suffix ORs."""
    P, m = old.shape
    pre = np.zeros((P + 1, m), bool)  # pre[s]: some slot below s is in, on new
    np.logical_or.accumulate(new, axis=0, out=pre[1:])
    suf = np.zeros((P + 1, m), bool)  # suf[s]: some slot from s on is in, on old
    np.logical_or.accumulate(old[::-1], axis=0, out=suf[P - 1 :: -1])
    return (pre[:-1] | suf[:-1]) != (pre[1:] | suf[1:])


_TABLE_SLOTS = 8  # memberships of up to 8 slots (4 features) have their event table


@functools.cache
def _event_table(P: int) -> np.ndarray:
    """:func:`event_slots` of every pair of memberships of ``P`` slots, as bit masks:
    ``table[old_code, new_code]`` has bit ``s`` set when the crossing at slot ``s`` is an event."""
    codes = np.arange(1 << P)
    bits = ((codes[None, :] >> np.arange(P)[:, None]) & 1).astype(bool)
    old, new = np.repeat(bits, 1 << P, axis=1), np.tile(bits, 1 << P)
    ev = event_slots(old, new) & (old != new)
    return (ev.astype(np.int64) << np.arange(P)[:, None]).sum(axis=0).reshape(1 << P, 1 << P)


def plan_jumps(old, new, j, mode, is_locked, off_code) -> JumpPlan:
    """The crossings, counters and detector decisions of the jumps of ``m`` runs: ``old`` and
    ``new`` memberships ``(2N, m)`` (boolean arrays), counters ``j`` and mode codes ``mode`` ``(m,)``,
    ``is_locked`` ``(m,)`` (:func:`locked`), ``off_code`` the strategy's OFF mode (None: none).
    The event flags are :func:`event_slots` (read from its table for up to 8 slots)."""
    old, new = np.asarray(old, dtype=bool), np.asarray(new, dtype=bool)
    ch = old != new
    P = ch.shape[0]
    slots, cols = np.nonzero(ch)
    if P <= _TABLE_SLOTS:  # the membership codes: bit s is slot s
        o = np.packbits(old, axis=0, bitorder="little")[0].astype(np.intp)
        mask = _event_table(P)[o, np.packbits(new, axis=0, bitorder="little")[0].astype(np.intp)]
        event = ((mask[cols] >> slots) & 1).astype(bool)
    else:
        event = event_slots(old, new)[slots, cols]
    jc = np.asarray(j, dtype=np.int64) + np.add.accumulate(ch, axis=0, dtype=np.int64)
    mode = np.asarray(mode, dtype=np.int8)
    mode_new = np.where(is_locked, mode, target_modes(new, off_code)).astype(np.int8)
    switched = mode_new != mode
    ncross = jc[-1] - j
    alone = switched & (ncross == 0)  # the end of a lock: a jump without a crossing
    return JumpPlan(
        slots, cols, jc[slots, cols], new[slots, cols], event, jc[-1] + alone, mode_new, switched, ncross + alone
    )


def resumed(mode_before, t, t_entry, j_after):
    """The switch out of ON at ``t`` ends an ON visit of zero length (entered at ``t``, after
    the first frame): the OFF mode resumes as it was (same held command, same prediction)."""
    return (mode_before == ON) & (t == t_entry) & (j_after > 0)


class ZenoCounter:
    """:func:`~ebvs_hybrid.hybrid.automaton.is_zeno` for many runs of one frame clock ``t_k = kT``:
    each run's jumps per frame in a ring of the frames a window can span (or, for windows of
    more than ``ring_max`` frames, each run's list of jump times)."""

    def __init__(self, m: int, jumps: int, window: float, T: float, ring_max: int = 64):
        self.jumps, self.window, self.T = jumps, window, T
        depth = int(np.ceil(window / T)) + 2
        self.ring = np.zeros((depth, m), np.int32) if depth <= ring_max else None
        self.times: list[list[float]] = [] if self.ring is not None else [[] for _ in range(m)]
        self.frame_of = [-1] * depth  # the frame each row of the ring counts

    def add(self, k: int, cols, count) -> np.ndarray:
        """Record ``count`` jumps of the columns ``cols`` at frame ``k``; the columns that are Zeno."""
        t = k * self.T
        if self.ring is None:
            zeno = []
            for c, n in zip(np.asarray(cols).tolist(), np.asarray(count).tolist()):
                lst = self.times[c]
                lst.extend([t] * n)
                if len(lst) >= self.jumps and lst[-1] - lst[-self.jumps] <= self.window:
                    zeno.append(c)
            return np.array(zeno, np.int64)
        D = len(self.ring)
        if self.frame_of[k % D] != k:  # the row last held an older frame
            self.ring[k % D] = 0
            self.frame_of[k % D] = k
        self.ring[k % D, cols] += np.asarray(count, np.int32)
        win = np.zeros(len(cols), np.int64)
        for f in range(max(0, k - D + 1), k + 1):
            if self.frame_of[f % D] == f and t - f * self.T <= self.window:
                win += self.ring[f % D, cols]
        return np.asarray(cols)[win >= self.jumps]

    def take(self, keep):
        """Keep the columns ``keep`` (the runs still active)."""
        if self.ring is not None:
            self.ring = np.take(self.ring, keep, axis=1)
        else:
            self.times = [self.times[i] for i in np.asarray(keep).tolist()]
