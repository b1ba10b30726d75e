"""The odometry prediction (servo/odometry.py): the estimated world points seen from the
controller's chain, equal to ``inv(wMe(q) eMc) ŵMo oP``, on numpy and traced by CasADi."""

import numpy as np

from ebvs_hybrid.jit.ops import NUMPY, CasadiOps
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.servo import odometry


def _setting(sc):
    wMo = sm.transl(0.01, -0.02, 0.03) @ sc.wMo
    cMe = sm.inv(sc.eMc)
    return odometry.world_points(wMo, sc.P_o), (cMe[:3, :3].tolist(), cMe[:3, 3].tolist()), wMo


def test_odometry_points_are_the_pose_chain(paper51):
    wP, cMe, wMo = _setting(paper51)
    rng = np.random.default_rng(0)
    for _ in range(3):
        q = paper51.q0 + 0.1 * rng.normal(size=paper51.q0.shape)
        P = np.array(odometry.odometry_points(NUMPY, paper51.robot.links, cMe, q.tolist(), wP.tolist()))
        ref = sm.transform_points(sm.inv(paper51.robot.fkine(q) @ paper51.eMc) @ wMo, paper51.P_o)
        np.testing.assert_allclose(P, ref, rtol=0, atol=1e-12)


def test_the_traced_odometry_is_the_numpy_one(paper51):
    import casadi as ca

    wP, cMe, _ = _setting(paper51)
    n, N = paper51.q0.size, wP.shape[1]
    q, pe = ca.SX.sym("q", n), ca.SX.sym("pe", 3 * N)
    rows = [[pe[r * N + j] for j in range(N)] for r in range(3)]
    X, Y, Z = odometry.odometry_points(CasadiOps(), paper51.robot.links, cMe, [q[i] for i in range(n)], rows)
    f = ca.Function("f", [q, pe], [ca.vertcat(*X, *Y, *Z)])
    ref = odometry.odometry_points(NUMPY, paper51.robot.links, cMe, paper51.q0.tolist(), wP.tolist())
    np.testing.assert_allclose(np.array(f(paper51.q0, wP.ravel())).ravel(), np.ravel(ref), rtol=0, atol=1e-14)
