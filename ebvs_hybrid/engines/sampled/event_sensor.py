"""The event camera between the sampled engine's frames (``[sensor] kind = "event-camera"``).

Between frames ``k`` and ``k+1`` the joints move as the engine stepped them
(:meth:`EventSensorLoop.path`): on the straight line ``q_k → q_{k+1}`` when the joint rates are
held over the frame (the zero-order hold), and on the servo's own closed form
``q_k + ∫ w`` (``Plant.servo_step``) when the rate is a state (``lag_s``, ``acceleration``);
the target as its motion says. The marks are
projected at every render step of the interval at once (the camera chain over the steps'
joints, :func:`~ebvs_hybrid.model.robot.camera_chain`, on arrays), rendered and turned into
events (:class:`~ebvs_hybrid.model.event_camera.EventCamera`), and the tracker
(:class:`~ebvs_hybrid.model.event_tracker.MarkTracker`) gives the marks' positions at
``t_{k+1}``; :meth:`EventSensorLoop.wake` is the rule of :mod:`~ebvs_hybrid.hybrid.wake`.

Example
-------
>>> from ebvs_hybrid.scenario.definition import load_scenario
>>> from ebvs_hybrid.hybrid.automaton import Automaton
>>> sc = load_scenario("paper-5.2")
>>> loop = EventSensorLoop(Automaton(sc, "predict"), sc.q0)
>>> loop.advance(0.0, sc.q0, 0.04, sc.q0)  # nothing moves: no event
>>> loop.events_count
0
"""

from __future__ import annotations

import numpy as np

from ebvs_hybrid.hybrid import wake
from ebvs_hybrid.hybrid.modes import Mode
from ebvs_hybrid.hybrid.wake import WAKE_FRAMES, belief, ego_features, motion_gap
from ebvs_hybrid.jit.ops import NUMPY
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.model.event_camera import EVENT_DTYPE, EventCamera
from ebvs_hybrid.model.event_tracker import MarkTracker
from ebvs_hybrid.model.robot import camera_chain

__all__ = ["EventSensorLoop"]


class EventSensorLoop:
    """The event camera and its tracker over one sampled run of automaton ``aut`` from ``q0``."""

    def __init__(self, aut, q0: np.ndarray, t0: float = 0.0):
        sc = aut.scenario
        self.aut, self.model = aut, sc.sensor
        self.steps = int(round(sc.frame_period / self.model.render_step_s))
        cMe = sm.inv(np.asarray(sc.eMc, dtype=float))  # the true camera: the sensor sees the truth
        self.cMe = (cMe[:3, :3].tolist(), cMe[:3, 3].tolist())
        uv, r = self.project(np.array([t0]), np.asarray(q0, dtype=float)[None])
        self.camera = EventCamera(self.model, sc.camera, t0, uv[0], r[0])
        self.tracker = MarkTracker(uv[0], r[0], t0=t0)
        self.chunks: list[np.ndarray] = []
        self.frame_t: list[float] = [t0]
        self.frame_events: list[int] = [0]
        self.errors: list[np.ndarray] = [np.zeros(uv.shape[2])]  # |tracked - true|∞ per mark per frame
        self.tracked = uv[0].copy()
        self.radius_px: list[float] = [float(np.mean(r[0]))]
        self._belief: tuple = (None, None)  # (last image time, ŵMo)
        self.wakes = 0
        self.over = 0  # the frames in a row with the gap above wake_px (WAKE_FRAMES wake)

    def project(self, times: np.ndarray, Q: np.ndarray):
        """The marks' centres ``(m, 2, N)`` and disc radii ``(m, N)`` px at the joints ``Q``
        ``(m, n)`` and ``times`` ``(m,)`` (the true camera, hand-eye and target)."""
        sc, plant = self.aut.scenario, self.aut.plant
        R, p, _ = camera_chain(NUMPY, sc.robot.links, self.cMe, list(Q.T))
        cMw = np.zeros((len(times), 4, 4))
        cMw[:, :3, :3] = np.moveaxis(np.asarray(R, dtype=float).reshape(3, 3, -1), 2, 0)
        cMw[:, :3, 3] = np.asarray(p, dtype=float).reshape(3, -1).T
        cMw[:, 3, 3] = 1.0
        if plant.time_varying:
            wMo = np.stack([plant.target_pose(float(t)) for t in times])
        else:
            wMo = np.broadcast_to(plant.wMo, (len(times), 4, 4))
        cMo = cMw @ wMo
        P = cMo[:, :3, :3] @ sc.P_o + cMo[:, :3, 3:]  # (m, 3, N)
        cam = sc.camera
        with np.errstate(divide="ignore", invalid="ignore"):
            Z = np.where(P[:, 2] > 1e-6, P[:, 2], np.nan)
            uv = np.stack([cam.fx * P[:, 0] / Z + cam.cx, cam.fy * P[:, 1] / Z + cam.cy], axis=1)
            r = cam.fx * (self.model.mark_diameter_m / 2) / Z
        return uv, r

    def path(self, q_a: np.ndarray, q_b: np.ndarray, h: np.ndarray, servo=None) -> np.ndarray:
        """The joints ``(m, n)`` at ``h`` ``(m,)`` s into a frame from ``q_a`` to ``q_b``: the line
        (the rates held over the frame: exact), or with ``servo = (w_a, v)`` (the servo's rates
        at the frame's start, the frame's camera twist) ``q_a + Δq(h)`` of the servo's closed
        form (``Plant.servo_step``, the step the engine took; its end is the engine's ``q_b``)."""
        q_a, q_b = np.asarray(q_a, dtype=float), np.asarray(q_b, dtype=float)
        if servo is None:
            return q_a[None] + (h / h[-1])[:, None] * (q_b - q_a)[None]
        plant, (w_a, v) = self.aut.plant, servo
        Q = q_a[None] + plant.servo_step(w_a, plant.commanded_rates(q_a, v), h)[1].T
        Q[-1] = q_b  # the engine's own end (a compiled kernel's rounding)
        return Q

    def advance(self, t_a: float, q_a: np.ndarray, t_b: float, q_b: np.ndarray, servo=None) -> None:
        """The interval ``t_a → t_b`` with the joints on :meth:`path` (``servo``: its argument)."""
        h = (t_b - t_a) * np.arange(self.steps + 1) / self.steps
        times = t_a + h
        Q = self.path(q_a, q_b, h, servo)
        uv, r = self.project(times, Q)
        ev = self.camera.advance(times, uv, r)
        self.chunks.append(ev)
        self.tracked = self.tracker.update(ev, t_b, np.nan_to_num(r[-1], nan=0.0))
        self.frame_t.append(t_b)
        self.frame_events.append(len(ev))
        self.errors.append(np.max(np.abs(self.tracked - uv[-1]), axis=0))
        self.radius_px.append(float(np.nanmean(r[-1])) if np.isfinite(r[-1]).any() else np.nan)

    @property
    def events_count(self) -> int:
        return self.camera.count

    def events(self) -> np.ndarray:
        """Every event of the run, in time order (:data:`~ebvs_hybrid.model.event_camera.EVENT_DTYPE`)."""
        return np.concatenate(self.chunks) if self.chunks else np.zeros(0, EVENT_DTYPE)

    def wake(self, d, t: float, q: np.ndarray):
        """The 0-based mark whose tracked position is more than ``wake_px`` from where the
        controller believes it (ego-motion, :mod:`~ebvs_hybrid.hybrid.wake`) in a free OFF
        mode at ``t``, the ``WAKE_FRAMES``-th frame in a row, or None (also when VVS finds no pose in the last image: a hold run's
        last image may not give one; then nothing is tested)."""
        aut = self.aut
        if d.mode is Mode.ON or aut.locked(d, t) or d.last_uv is None or d.last_q is None:
            self.over = 0
            return None
        if self._belief[0] != d.last_t:
            self._belief = (d.last_t, belief(aut, d))
        if self._belief[1] is None:
            self.over = 0
            return None
        believed = ego_features(aut, self._belief[1], q)[0]
        margin = wake.wake_margin(
            NUMPY,  # through its module: the one definition (hybrid/pieces.py)
            self.model.wake_px,
            self.tracked.T.ravel(),
            believed.T.ravel(),
        )
        self.over = self.over + 1 if margin < 0 else 0
        if self.over >= WAKE_FRAMES:
            self.wakes += 1
            self.over = 0
            return motion_gap(self.tracked, believed)[1]
        return None

    def summary(self) -> dict:
        """The stream's and the tracker's figures: events, events per frame interval, the
        tracking error (max and RMS over the frames and marks, px), the wakes."""
        err = np.array(self.errors)
        ok = err[np.isfinite(err)]
        return {
            "event_camera_events": int(self.events_count),
            "tracker_error_px": {
                "max": float(ok.max()) if ok.size else None,
                "rms": float(np.sqrt(np.mean(ok**2))) if ok.size else None,
            },
            "motion_wakes": int(self.wakes),
        }
