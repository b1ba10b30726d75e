"""Waking the blind modes: an event camera's tracked marks against what the controller believes.

In an OFF mode the controller takes no image, so a target that moves goes unseen (the region
generator watches the true features' regions, which a target at rest in the OFF region never
leaves). With an event camera (:mod:`~ebvs_hybrid.model.event_camera`) the marks are tracked
from their events (:mod:`~ebvs_hybrid.model.event_tracker`) and compared, every frame, with the
features the controller believes *from the arm's own motion* (ego-motion, as Vasco et al.
2017 detect independent motion):

    s_ego(q) = pr(inv(wMe(q) eMc) ŵMo oP),    ŵMo = wMe(q_s) eMc VVS(p_s)

(``ŵMo`` the target pose estimated once at the last image ``p_s`` taken at joints ``q_s``:
odometry's estimate, :func:`target_estimate`; ``q`` the joint readings). A gap
``‖s_track − s_ego‖∞ > wake_px`` on ``WAKE_FRAMES = 2`` frames in a row is an event: the
automaton jumps to ON as at a region crossing, logged with region ``motion`` (``event = true``; feature: the mark with the
largest gap). The dwell lock applies as to every switch.

Why the arm's own motion does not wake it: ``s_ego`` moves with the camera, so on a static
target (and the controller's true calibration) ``s_ego`` is where the marks are, whatever
the OFF mode commands (a held twist, a predicted path, odometry); the gap is the tracker's
error alone, which stays below ``wake_px`` (1-2 px; it can pass it for one frame where the
image motion turns sharply, at a switch on a violent start: hence the two frames). The belief is not the OFF mode's own features
(the predicted ``s(τ)`` of eq. 10 drifts from the real ones as the arm follows it:
``prediction_error_px`` reaches tens of pixels on paper-5.2, and would wake it at once).

**The wake margin**, written once (:func:`wake_margin`, against :mod:`~ebvs_hybrid.jit.ops`)::

    g_wake = wake_px - ‖s - s_ego‖∞         (a wake where it is negative)

The sampled engine's rule reads it on the tracked marks at every frame (``s`` the tracker's);
the continuous engine's ideal sensor is the guard ``g_wake(q, t)`` on the true features in a
free OFF mode (:class:`WakeWatch`, armed by :func:`wake_watch`): its crossing from above is
located on the arc and certified like the region guards
(:mod:`~ebvs_hybrid.engines.continuous.guard_scan`). On a static target and the true
calibration ``s_ego(q) = s(q)``: ``g_wake = wake_px`` all along, no wake (the ideal sensor has
no tracker error, so no second frame is needed either).

Example
-------
>>> from ebvs_hybrid.scenario.definition import load_scenario
>>> from ebvs_hybrid.hybrid.automaton import Automaton
>>> sc = load_scenario("paper-5.2")
>>> aut = Automaton(sc, "predict")
>>> obs = aut.plant.observe(sc.q0)
>>> w = target_estimate(aut, obs.uv, sc.q0)
>>> bool(np.abs(ego_features(aut, w, sc.q_star)[0] - sc.s_star).max() < 1e-6)
True
"""

from __future__ import annotations

import numpy as np

from ebvs_hybrid.errors import VVSError
from ebvs_hybrid.hybrid.modes import Mode
from ebvs_hybrid.hybrid.regions import Crossing
from ebvs_hybrid.jit.ops import NUMPY, fmax_all
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.servo import odometry
from ebvs_hybrid.servo.vvs import estimate_pose

__all__ = [
    "WAKE_REGION",
    "WAKE_FRAMES",
    "target_estimate",
    "ego_features",
    "motion_gap",
    "wake_margin",
    "belief",
    "WakeWatch",
    "wake_watch",
    "wake_jump",
]

WAKE_REGION = "motion"  # the region a wake is logged with
WAKE_FRAMES = 2  # frames in a row the gap must stay above wake_px (a tracker's one-frame slip does not wake)


def target_estimate(aut, uv, q) -> np.ndarray:
    """``ŵMo = wMe(q) eMc VVS(uv)``: the target in the world from the image ``uv`` taken at
    joints ``q``, through the controller's camera and hand-eye model."""
    start = estimate_pose(aut.camera_model, aut.scenario.P_o, uv, cMo0=aut.cMo_end())
    return aut.scenario.robot.fkine(q) @ aut.eMc_model @ start.cMo


def controller_cMe(aut) -> tuple:
    """``(R rows, p)`` of ``inv(eMc)`` for the controller's hand-eye model."""
    cMe = sm.inv(aut.eMc_model)
    return cMe[:3, :3].tolist(), cMe[:3, 3].tolist()


def ego_features(aut, wMo_est, q):
    """``(s, Z)``: the features and depths the controller expects at joints ``q`` if the
    target is where ``wMo_est`` says (``(2, N)``, ``(N,)``): the odometry prediction's piece
    (:func:`~ebvs_hybrid.servo.odometry.odometry_points`, what the kernels trace), projected
    with the controller's camera."""
    wP = odometry.world_points(wMo_est, aut.scenario.P_o).tolist()
    qs = np.asarray(q, dtype=float).tolist()
    P_c = np.array(odometry.odometry_points(NUMPY, aut.scenario.robot.links, controller_cMe(aut), qs, wP), float)
    return aut.camera_model.project(P_c), P_c[2]


def motion_gap(tracked: np.ndarray, believed: np.ndarray) -> tuple[float, int]:
    """``(‖tracked − believed‖∞, i)``: the gap and the 0-based mark where it is largest.

    >>> motion_gap(np.array([[1.0, 5.0], [0.0, 0.0]]), np.zeros((2, 2)))
    (5.0, 1)
    """
    g = np.max(np.abs(np.asarray(tracked, dtype=float) - believed), axis=0)
    i = int(np.argmax(g))
    return float(g[i]), i


def wake_margin(ops, wake_px, s, s_ego):
    """``g_wake = wake_px - max_r |s_r - s_ego,r|`` over the coordinates ``s`` and ``s_ego``
    (sequences of the same length and order, e.g. ``u1, v1, u2, ...``): positive while the
    marks are where the controller believes them, negative is a wake.

    >>> float(wake_margin(NUMPY, 4.0, [1.0, 5.0, 0.0], [0.0, 0.0, 0.0]))
    -1.0
    """
    return wake_px - fmax_all(ops, [ops.fabs(a - b) for a, b in zip(s, s_ego)])


def belief(aut, d):
    """``ŵMo`` the OFF mode ``d`` believes: odometry's estimate, else :func:`target_estimate`
    from its last image; None when it has no image or VVS finds no pose there (nothing is
    tested then)."""
    if d.last_uv is None or d.last_q is None:
        return None
    if d.wMo_est is not None:
        return d.wMo_est
    try:
        return target_estimate(aut, d.last_uv, d.last_q)
    except VVSError:  # a hold run's last image may not give one
        return None


class WakeWatch:
    """The continuous engine's ideal event sensor over one free OFF segment: the believed
    target ``ŵMo`` (:func:`belief`), its features at any joints and the wake margin.

    The margin's rate (the scan's bound): ``ġ_wake`` is at most ``max_r |ḋ_r|`` with
    ``d = s - s_ego`` and ``ḋ = (A - A_ego) q̇ + ∂s/∂t``, ``A = L(s, Z) cJ(q)`` the true
    image's Jacobian, ``A_ego = L̂(s_ego, Z_ego) cĴ(q)`` the believed one (the controller's
    intrinsics and hand-eye: ``s_ego`` is a static world point seen through them), :meth:`jacobian`.
    """

    def __init__(self, aut, wMo_est):
        self.aut, self.wake_px = aut, float(aut.scenario.sensor.wake_px)
        self.wMo = np.asarray(wMo_est, dtype=float)

    def joints(self, q) -> np.ndarray:
        """The joints of a state ``q`` (its first rows: a servo's rates follow them, when a state)."""
        return np.asarray(q, dtype=float)[: self.aut.scenario.q0.shape[0]]

    def believed(self, q):
        """``(s_ego (2, N), Z_ego (N,))`` at joints ``q``."""
        return ego_features(self.aut, self.wMo, self.joints(q))

    def gap(self, uv, q) -> np.ndarray:
        """``d = s - s_ego`` (2N,), rows ``u1, v1, u2, ...``, ``uv`` the true features ``(2, N)``."""
        return (np.asarray(uv, dtype=float) - self.believed(q)[0]).T.ravel()

    def margin(self, uv, q) -> float:
        """``g_wake`` at the true features ``uv`` seen at joints ``q``."""
        s_ego = self.believed(q)[0]
        return float(wake_margin(NUMPY, self.wake_px, np.ravel(np.asarray(uv, dtype=float).T), np.ravel(s_ego.T)))

    def feature(self, uv, q) -> int:
        """The 0-based mark with the largest gap (the one a wake is logged with)."""
        return motion_gap(uv, self.believed(q)[0])[1]

    def jacobian(self, q) -> np.ndarray:
        """``A_ego = L̂(s_ego, Z_ego) cĴ(q)`` (2N × n): ``ṡ_ego = A_ego q̇``."""
        aut = self.aut
        s, Z = self.believed(q)
        return aut.camera_model.interaction_matrix(s, Z) @ aut.scenario.robot.jacobc(self.joints(q), aut.eMc_model)


def wake_watch(aut, d, t: float) -> WakeWatch | None:
    """The ideal sensor armed for a segment starting at ``t`` in ``d``: an event camera, a
    free OFF mode (not ON, not locked) with a belief; else None."""
    if not aut.scenario.sensor.is_event_camera or d.mode is Mode.ON or aut.locked(d, t):
        return None
    w = belief(aut, d)
    return None if w is None else WakeWatch(aut, w)


def wake_jump(aut, d, t: float, feature: int, obs=None):
    """The jump of a wake at ``t``: ``(d_new, [crossing])``, ``j`` advanced by one, the
    dwell lock, the reset into ON (:meth:`~ebvs_hybrid.hybrid.automaton.Automaton.enter`)."""
    c = Crossing(t, d.j + 1, feature + 1, WAKE_REGION, "in", event=True)
    d = d.replace(j=d.j + 1, locked_until=t + aut.scenario.dwell)
    return aut.enter(d, Mode.ON, t, obs), [c]
