"""The terminal set of the hybrid automaton: how a run ends, in one priority order.

A run ends at the first state where one of these holds; when several hold at once, the first
in this list is the outcome (:data:`ORDER`):

1. ``non_finite_state``: the joints or the camera-frame points are not finite (nothing else
   is read);
2. ``vvs_failure``: the reset of the jump taken at this state failed (no pose estimate);
3. ``zeno``: the jump taken at this state made the last ``k`` jumps fall within ``Δt``
   (:func:`~ebvs_hybrid.hybrid.automaton.is_zeno`);
4. the fault margins, the first negative one in :data:`FAULTS` order: a point behind the
   camera, a feature out of the image, a joint limit, a singularity, a camera retreat;
5. ``converged``: ``tolerance − ‖s − s*‖∞ > 0``;
6. the end of time ``t ≥ t_max``: ``local_minimum`` when ``‖v_c‖ < V_LOCAL_MIN``, else
   ``timeout``.

:func:`terminal_codes` is the one definition, written over numpy so that one call decides
one state (scalars, margins ``(5,)``) or ``A`` runs at once (margins ``(5, A)``, the rest
``(A,)`` or scalars): the sampled engine's batch calls it on its arrays, the single run,
the continuous engine and :meth:`~ebvs_hybrid.hybrid.automaton.Automaton.terminal` through
:func:`terminal`, its scalar face. Every value has a neutral default (finite, no failed
reset, not Zeno, no margin negative, not converged, not at the end), so a driver that
learns the values of a state in stages (the faults before the image is processed, the
convergence and the clock after) calls it once per stage: because the stages are in
priority order, the first outcome found is the verdict of one call on all the values.

Example
-------
>>> terminal([0.1, -2.0, 0.3, -0.1, 1.0], conv=5.0)  # two faults and convergence at once
<Outcome.LEFT_IMAGE: 'feature_left_image'>
>>> terminal([0.1, 2.0, 0.3, 0.1, 1.0], conv=-1.0, zeno=True), terminal(conv=0.2, t=4.0, t_max=4.0)
(<Outcome.ZENO: 'zeno'>, <Outcome.CONVERGED: 'converged'>)
>>> terminal(conv=-0.2, t=4.0, t_max=4.0, v_norm=1e-6), terminal(conv=-0.2, t=3.9, t_max=4.0) is None
(<Outcome.LOCAL_MINIMUM: 'local_minimum'>, True)
>>> terminal_codes([[1.0, -1.0], [1.0, 1.0], [1.0, 1.0], [1.0, 1.0], [1.0, 1.0]], conv=[1.0, 1.0]).tolist()
[1, 3]
"""

from __future__ import annotations

import functools
import operator

import numpy as np

from ebvs_hybrid.hybrid.modes import Outcome

__all__ = ["FAULTS", "ORDER", "AT_STATE", "CODES", "OUTCOMES", "EXTRAS", "V_LOCAL_MIN", "terminal_codes", "terminal"]

# Fault guards: a run ends with the outcome when its margin goes negative. Checked in this
# fixed priority order when several fail at once.
FAULTS = (
    Outcome.BEHIND_CAMERA,
    Outcome.LEFT_IMAGE,
    Outcome.JOINT_LIMIT,
    Outcome.SINGULARITY,
    Outcome.CAMERA_RETREAT,
)

V_LOCAL_MIN = 1e-4  # |v_c| below this at timeout, error above tolerance: local minimum

# The priority order of the module docstring.
ORDER = (
    Outcome.NON_FINITE,
    Outcome.VVS_FAILURE,
    Outcome.ZENO,
    *FAULTS,
    Outcome.CONVERGED,
    Outcome.LOCAL_MINIMUM,
    Outcome.TIMEOUT,
)
assert set(ORDER) == set(Outcome)

# The outcomes decided at the state itself (before a frame's image is processed); the others,
# convergence and the end of time, end the run after its frame.
AT_STATE = ORDER[: ORDER.index(Outcome.CONVERGED)]

# An outcome's integer code (the sampled engine's arrays); 0: the run goes on.
CODES = {o: i + 1 for i, o in enumerate(Outcome)}
OUTCOMES = (None, *Outcome)  # OUTCOMES[code]
_C = {o: np.int8(c) for o, c in CODES.items()}

# The continuous engine's terminal margins ("extras"), in the order of its extras vector: the
# convergence margin (an event on its rise), then the fault margins (on their fall). A located
# root of extras[i] ends the run as EXTRAS[i].
EXTRAS = (Outcome.CONVERGED, *FAULTS)

_NO_FAULT = np.ones(len(FAULTS))


def _conditions(margins, conv, finite, vvs_failed, zeno, t, t_max, v_norm) -> tuple:
    """The condition of each outcome of :data:`ORDER`, in that order (bools or arrays; numpy's
    comparisons are quiet on NaN: a NaN value holds no condition). The one statement of the
    order: :func:`terminal_codes` and :func:`terminal` both read it."""
    neg = np.asarray(margins, dtype=float) < 0.0
    at_end = np.greater_equal(t, t_max)
    return (
        np.logical_not(finite),
        vvs_failed,
        zeno,
        *neg,
        np.greater(conv, 0.0),
        at_end & np.less(v_norm, V_LOCAL_MIN),
        at_end,
    )


_ORDER_CODES = tuple(_C[o] for o in ORDER)


def terminal_codes(
    margins=_NO_FAULT,
    conv=np.nan,
    finite=True,
    vvs_failed=False,
    zeno=False,
    t=-np.inf,
    t_max=np.inf,
    v_norm=np.inf,
) -> np.ndarray:
    """The outcome codes (:data:`CODES`, 0: none) of the states given, in :data:`ORDER`.

    ``margins`` ``(5,)`` or ``(5, A)``: the fault margins in :data:`FAULTS` order (NaN is no
    verdict); ``conv``: ``tolerance − ‖s − s*‖∞``; ``finite``: the joints and points are
    finite; ``vvs_failed``, ``zeno``: the verdicts of a jump taken at the state; ``t``,
    ``t_max`` (any one unit, e.g. frames); ``v_norm``: ``‖v_c‖``, read at the end of time only.
    Scalars or ``(A,)`` arrays, broadcast together; the codes have their shape.
    """
    conds = _conditions(margins, conv, finite, vvs_failed, zeno, t, t_max, v_norm)
    held = functools.reduce(operator.or_, conds)
    code = np.zeros(np.shape(held), np.int8)
    if not np.asarray(held).any():
        return code  # nothing holds (most frames of a batch)
    for cond, c in zip(conds[::-1], _ORDER_CODES[::-1]):  # the lowest priority first: each overrides those below
        if np.ndim(cond) or cond:  # (a scalar that does not hold changes nothing)
            np.copyto(code, c, where=cond)
    return code


def terminal(
    margins=_NO_FAULT,
    conv=np.nan,
    finite=True,
    vvs_failed=False,
    zeno=False,
    t=-np.inf,
    t_max=np.inf,
    v_norm=np.inf,
) -> Outcome | None:
    """:func:`terminal_codes` of one state: its :class:`Outcome`, or None (the run goes on):
    the first outcome of :data:`ORDER` whose condition holds (on scalars, without arrays)."""
    conds = _conditions(margins, conv, finite, vvs_failed, zeno, t, t_max, v_norm)
    return next((o for cond, o in zip(conds, ORDER) if cond), None)
