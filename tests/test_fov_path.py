"""The planned blind-zone path (servo/fov_path.py): Rodrigues' exponential, the waypoints'
interpolation and the bent path, on numpy floats and traced by CasADi alike."""

import numpy as np
import pytest

from ebvs_hybrid.jit.ops import NUMPY, CasadiOps
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.servo import fov_path, path_params
from ebvs_hybrid.servo.prediction import FeaturePredictor


def _pose(R, t):
    return sm.se3(np.array(R, dtype=float), np.array(t, dtype=float))


@pytest.mark.parametrize("scale", [0.0, 1e-8, 1e-3, 0.4, 2.5])
def test_twist_exp_is_the_exponential_map(scale):
    rng = np.random.default_rng(3)
    for _ in range(5):
        xi = scale * rng.normal(size=6)
        R, t = fov_path.twist_exp(NUMPY, xi.tolist())
        np.testing.assert_allclose(_pose(R, t), sm.exp_twist(xi), rtol=0, atol=1e-14)


def test_waypoint_twist_is_linear_between_the_waypoints():
    rng = np.random.default_rng(1)
    K = fov_path.WAYPOINTS
    delta = rng.normal(size=(K + 1, 6))
    for a in (0.0, 0.03, 0.5, 0.77, 0.999):
        d = fov_path.waypoint_twist(NUMPY, delta.tolist(), a)
        ref = [np.interp(a, np.linspace(0, 1, K + 1), delta[:, c]) for c in range(6)]
        np.testing.assert_allclose(d, ref, rtol=0, atol=1e-14)


def _line():
    P_o = np.array([[-0.05, 0.05, 0.05, -0.05], [-0.05, -0.05, 0.05, 0.05], [0, 0, 0, 0.0]])
    start = sm.transl(0.05, -0.02, 0.6) @ sm.rpy2tr(0.1, -0.2, 0.7)
    return FeaturePredictor((550, 550, 320, 240), P_o, start, sm.transl(0, 0, 0.5), 0.4)


def test_no_bend_is_the_straight_line_bit_for_bit():
    line = _line()
    pp, zero = line.params.tolist(), [[0.0] * 6] * (fov_path.WAYPOINTS + 1)
    for a in (0.0, 0.2, 0.9):
        assert fov_path.planned_path_pose(NUMPY, pp, a, zero) == path_params.path_pose(NUMPY, pp, a, False)


def test_the_traced_path_is_the_numpy_one():
    """The kernels' form (CasADi SX, the waypoints and α symbols) against numpy floats."""
    import casadi as ca

    line = _line()
    K = fov_path.WAYPOINTS
    delta = 0.05 * np.random.default_rng(2).normal(size=(K + 1, 6))
    delta[0] = delta[K] = 0.0
    a, d = ca.SX.sym("a"), ca.SX.sym("d", 6 * (K + 1))
    rows = [[d[6 * k + c] for c in range(6)] for k in range(K + 1)]
    X, Y, Z = fov_path.planned_path_points(CasadiOps(), line.params.tolist(), a, rows, line.P_o.tolist())
    f = ca.Function("f", [a, d], [ca.vertcat(*X, *Y, *Z)])
    for alpha in (0.0, 0.31, 0.62, 0.999):
        ref = fov_path.planned_path_points(NUMPY, line.params.tolist(), alpha, delta.tolist(), line.P_o.tolist())
        got = np.array(f(alpha, delta.ravel())).ravel()
        np.testing.assert_allclose(got, np.ravel(ref), rtol=0, atol=1e-14)
