"""The odometry prediction (strategy ``odometry``): the features the controller expects from
its joint readings while blind, the one definition of every engine.

At the last image the target is estimated in the world once, ``ŵP = ŵMo oP`` with ``ŵMo =
wMe(q_s) eMc VVS(p_s)`` (:func:`world_points`); while blind the points are seen from the
camera that the controller's own kinematics put at the joints ``q`` (its hand-eye model
``eMc``), ``P̂_c = cMw(q) ŵP`` (:func:`odometry_points`, on the camera chain of
:func:`~ebvs_hybrid.model.robot.camera_chain`), and the law runs on their projection: closed
loop on the kinematics instead of open loop in time.

>>> from ebvs_hybrid.jit.ops import NUMPY
>>> eye = ([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], [0.0, 0.0, 0.5])
>>> odometry_points(NUMPY, (), eye, [], ((0.1,), (0.0,), (0.0,)))  # no links: cMw = cMe
([0.1], [0.0], [0.5])
"""

from __future__ import annotations

import numpy as np

from ebvs_hybrid.jit.ops import add, dot
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.model import robot

__all__ = ["odometry_points", "world_points"]


def odometry_points(ops, links, cMe, q, wP):
    """``P̂_c = cMw(q) ŵP``: the estimated world points ``wP`` (3 rows of N) in the camera
    frame of the chain ``links`` (:func:`~ebvs_hybrid.model.robot.link_table`) with the
    controller's ``cMe = inv(eMc)`` (``(R rows, p)``) at the joints ``q``: lists ``X, Y, Z``."""
    R, p, _ = robot.camera_chain(ops, links, cMe, q)
    cols = [[wP[0][j], wP[1][j], wP[2][j]] for j in range(len(wP[0]))]
    return tuple([add(dot(R[r], Pj), p[r]) for Pj in cols] for r in range(3))


def world_points(wMo_est, P_o) -> np.ndarray:
    """``ŵP = ŵMo oP`` ``(3, N)``: the target's points where the estimate at the last image put them."""
    return sm.transform_points(np.asarray(wMo_est, dtype=float), np.asarray(P_o, dtype=float))
