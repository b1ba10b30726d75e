"""Delay and processing time: when a command acts (the ``[timing]`` fields of a scenario).

The paper's claim is about processing time ("the image is processed only when needed"); this
module says what an image costs in time. A command computed from an image taken at ``t``
acts on the robot from ``t + L``, with the latency

    L = delay_s + processing_s + processing_px_s · A_roi,

``delay_s`` the transport delay (camera to controller to robot), ``processing_s`` the fixed
cost of processing one image and ``processing_px_s`` a cost per pixel of the region of
interest, ``A_roi`` the area (px²) of the bounding box of the image's features grown by
``roi_margin_px`` on each side and clipped to the image. A command computed without an image
(the prediction of ``OFF_PREDICT`` and ``OFF_ODOMETRY``, the base-frame hold) acts from
``t + delay_s``. Processing is pipelined: an image may be taken while the last one is
processed, and every command is delivered, in the order the commands were computed (a command
never acts after a newer one). Before the first command acts the robot is at rest.

:class:`CommandQueue` holds the commands with the time from which each acts; the sampled
engine applies, over each frame, the time average of the acting command (its zero-order hold
on the joint rates, ``q_{k+1} = q_k + T cJ(q_k)⁺ v̄_k``), the continuous engine stops its flow
at each activation. Times are kept in frame units (``t/T``), so a delay of exactly ``k``
frames shifts the commands by exactly ``k`` frames.

Example
-------
>>> import numpy as np
>>> q = CommandQueue(2)
>>> q.push(0.5, np.array([1.0, 0.0]))  # issued at frame 0, acts from frame 0.5
>>> q.average(0.0, 1.0).tolist()  # half a frame at rest, half at the command
[0.5, 0.0]
>>> roi_area(np.array([[10.0, 20.0], [30.0, 50.0]]), 5.0, 640, 480)  # (10 + 10) x (20 + 10)
600.0
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Latency", "CommandQueue", "roi_area"]

_SNAP = 1e-9  # a latency within this many frames of a whole number of frames is that number


def roi_area(uv: np.ndarray, margin_px: float, W: float, H: float) -> float:
    """The area (px²) of the features' bounding box grown by ``margin_px``, clipped to the image."""
    uv = np.asarray(uv, dtype=float)
    u0, u1 = max(0.0, float(uv[0].min()) - margin_px), min(float(W), float(uv[0].max()) + margin_px)
    v0, v1 = max(0.0, float(uv[1].min()) - margin_px), min(float(H), float(uv[1].max()) + margin_px)
    return max(0.0, u1 - u0) * max(0.0, v1 - v0)


@dataclass(frozen=True)
class Latency:
    """A scenario's timing fields (module docstring) and the frame period ``T``."""

    delay_s: float
    processing_s: float
    processing_px_s: float
    roi_margin_px: float
    T: float
    W: float
    H: float

    @classmethod
    def of(cls, sc) -> Latency:
        return cls(
            sc.delay_s,
            sc.processing_s,
            sc.processing_px_s,
            sc.roi_margin_px,
            sc.frame_period,
            sc.camera.width,
            sc.camera.height,
        )

    @property
    def active(self) -> bool:
        """Some command acts later than it is computed."""
        return self.delay_s > 0 or self.processing_s > 0 or self.processing_px_s > 0

    def image_frames(self, uv: np.ndarray) -> float:
        """``L/T`` for a command from the image with features ``uv``."""
        L = self.delay_s + self.processing_s
        if self.processing_px_s > 0:
            L += self.processing_px_s * roi_area(uv, self.roi_margin_px, self.W, self.H)
        return _snap(L / self.T)

    def command_frames(self) -> float:
        """``delay_s/T`` for a command computed without an image."""
        return _snap(self.delay_s / self.T)


def _snap(x: float) -> float:
    r = round(x)
    return float(r) if abs(x - r) < _SNAP else float(x)


class CommandQueue:
    """The commands issued so far, each with the time (frame units) from which it acts; the
    acting command at ``t`` is the newest issued one whose time has come (zero before any)."""

    def __init__(self, dim: int = 6):
        self.zero = np.zeros(dim)
        self.items: list[tuple[float, np.ndarray]] = []  # in issue order

    def push(self, t_act: float, v: np.ndarray) -> None:
        self.items.append((float(t_act), np.array(v, dtype=float)))

    def acting(self, t: float) -> np.ndarray:
        """The command acting at ``t`` (an activation within ``1e-9`` frames of ``t`` has come:
        a time ``kT/T`` a rounding away from ``k`` is ``k``)."""
        for t_act, v in reversed(self.items):
            if t_act <= t + _SNAP:
                return v
        return self.zero

    def next_change(self, t: float) -> float:
        """The first activation time after ``t`` (``inf``: none; the tolerance of :meth:`acting`)."""
        later = [a for a, _ in self.items if a > t + _SNAP]
        return min(later) if later else float("inf")

    def average(self, t0: float, t1: float) -> np.ndarray:
        """The time average of the acting command over ``[t0, t1]`` (exactly the acting command
        when it does not change inside)."""
        cuts = sorted({a for a, _ in self.items if t0 < a < t1})
        if cuts:
            edges = [t0, *cuts, t1]
            pieces = [(b - a) * self.acting(a) for a, b in zip(edges[:-1], edges[1:])]
            v = np.sum(pieces, axis=0) / (t1 - t0)
        else:
            v = self.acting(t0)
        self._prune(t1)
        return v

    def _prune(self, t: float) -> None:
        """Forget the commands a newer one acting by ``t`` has superseded."""
        for i in range(len(self.items) - 1, -1, -1):
            if self.items[i][0] <= t:
                del self.items[:i]
                return
