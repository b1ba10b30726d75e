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

from ebvs_hybrid.hybrid.modes import Mode
from ebvs_hybrid.hybrid.regions import Crossing
from ebvs_hybrid.jit.ops import NUMPY
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.servo import odometry
from ebvs_hybrid.servo.vvs import estimate_pose

__all__ = ["WAKE_REGION", "WAKE_FRAMES", "target_estimate", "ego_features", "motion_gap", "wake_jump"]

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


def wake_jump(aut, d, t: float, feature: int, obs=None):
    """The jump of a wake at ``t``: ``(d_new, [crossing])``, ``j`` advanced by one, the
    dwell lock, the reset into ON (:meth:`~ebvs_hybrid.hybrid.automaton.Automaton.enter`)."""
    c = Crossing(t, d.j + 1, feature + 1, WAKE_REGION, "in", event=True)
    d = d.replace(j=d.j + 1, locked_until=t + aut.scenario.dwell)
    return aut.enter(d, Mode.ON, t, obs), [c]
