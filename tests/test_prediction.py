"""Tests of ebvs_hybrid.servo.prediction.FeaturePredictor: the straight-line path of the target's
pose from cMo_start (tau = 0) to cMo_end (tau -> infinity), alpha = 1 - exp(-tau/beta)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation, Slerp

from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.model.camera import PinholeCamera
from ebvs_hybrid.servo.prediction import FeaturePredictor

SETTINGS = settings(max_examples=40, deadline=None)

CAM = PinholeCamera(fx=550.0, fy=550.0, cx=320.0, cy=240.0, width=640, height=480)
P_O = np.array([[-0.06, 0.06, 0.06, -0.06], [-0.06, -0.06, 0.06, 0.06], [0.0, 0.0, 0.0, 0.0]])


@st.composite
def poses(draw):
    """cMo with the target 0.4..1.2 m in front and tilted up to ~40 degrees."""
    rv = np.array([draw(st.floats(-0.4, 0.4)) for _ in range(3)])
    t = np.array([draw(st.floats(-0.1, 0.1)), draw(st.floats(-0.1, 0.1)), draw(st.floats(0.4, 1.2))])
    return sm.se3(Rotation.from_rotvec(rv).as_matrix(), t)


betas = st.floats(0.05, 5.0)


def project(cMo):
    return CAM.project(sm.transform_points(cMo, P_O))


@SETTINGS
@given(poses(), poses(), betas)
def test_start_pose_at_entry(cMo_s, cMo_e, beta):
    pred = FeaturePredictor(CAM, P_O, cMo_s, cMo_e, beta)
    assert pred.alpha(0.0) == 0.0
    assert np.allclose(pred.pose(0.0), cMo_s, atol=1e-12)
    assert np.allclose(pred.features(0.0), project(cMo_s), atol=1e-9)


@SETTINGS
@given(poses(), poses(), betas)
def test_end_pose_as_tau_grows(cMo_s, cMo_e, beta):
    pred = FeaturePredictor(CAM, P_O, cMo_s, cMo_e, beta)
    tau = 50 * beta
    assert np.allclose(pred.pose(tau), cMo_e, atol=1e-9)
    assert np.allclose(pred.features(tau), project(cMo_e), atol=1e-6)

    # monotone approach: the pose's distance to the end pose shrinks over time (the features'
    # pixel error need not: the projection is not monotone along a turning path)
    def dist(T):
        ang = Rotation.from_matrix(T[:3, :3] @ cMo_e[:3, :3].T).magnitude()
        return np.linalg.norm(T[:3, 3] - cMo_e[:3, 3]), ang

    errs = [dist(pred.pose(k * beta)) for k in (0.5, 1, 2, 4, 8)]
    assert all(b[0] <= a[0] + 1e-12 and b[1] <= a[1] + 1e-9 for a, b in zip(errs, errs[1:]))


@SETTINGS
@given(betas, st.floats(0.0, 100.0))
def test_alpha_law(beta, tau):
    pred = FeaturePredictor(CAM, P_O, sm.transl(0, 0, 1), sm.transl(0, 0, 0.5), beta)
    a = pred.alpha(tau)
    assert a == pytest.approx(1.0 - np.exp(-tau / beta), abs=1e-15)
    assert 0.0 <= a <= 1.0


def test_alpha_known_values_and_negative_tau():
    pred = FeaturePredictor(CAM, P_O, sm.transl(0, 0, 1), sm.transl(0, 0, 0.5), beta=0.4)
    assert pred.alpha(0.4) == pytest.approx(1 - np.exp(-1))
    assert pred.alpha(0.8) == pytest.approx(1 - np.exp(-2))
    assert pred.alpha(-1.0) == 0.0  # before entry: clamped to the start
    assert pred.alpha(1e-12) == pytest.approx(2.5e-12, rel=1e-6)  # expm1: no loss of precision


@SETTINGS
@given(poses(), poses(), betas, st.floats(0.0, 10.0))
def test_translation_is_on_the_straight_line(cMo_s, cMo_e, beta, k):
    pred = FeaturePredictor(CAM, P_O, cMo_s, cMo_e, beta)
    tau = k * beta
    t = pred.pose(tau)[:3, 3]
    ts, te = cMo_s[:3, 3], cMo_e[:3, 3]
    d = te - ts
    # collinear with start and end, at the fraction alpha of the way
    assert np.allclose(np.cross(t - ts, d), 0.0, atol=1e-12)
    assert np.allclose(t, ts + pred.alpha(tau) * d, atol=1e-12)
    if np.linalg.norm(d) > 1e-6:
        frac = (t - ts) @ d / (d @ d)
        assert -1e-12 <= frac <= 1 + 1e-12


@SETTINGS
@given(poses(), poses(), betas, st.floats(0.0, 10.0))
def test_rotation_matches_scipy_slerp(cMo_s, cMo_e, beta, k):
    pred = FeaturePredictor(CAM, P_O, cMo_s, cMo_e, beta)
    tau = k * beta
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix([cMo_s[:3, :3], cMo_e[:3, :3]]))
    a = 1.0 - np.exp(-tau / beta)
    assert np.allclose(pred.pose(tau)[:3, :3], slerp([a]).as_matrix()[0], atol=1e-10)
    # and it agrees with geometry.interpolate at the same alpha
    assert np.allclose(pred.pose(tau), sm.interpolate(cMo_s, cMo_e, a), atol=1e-10)


@SETTINGS
@given(poses(), poses(), betas)
def test_continuity_at_entry(cMo_s, cMo_e, beta):
    pred = FeaturePredictor(CAM, P_O, cMo_s, cMo_e, beta)
    assert np.allclose(pred.features(1e-9), pred.features(0.0), atol=1e-5)
    assert np.allclose(pred.pose(1e-9), pred.pose(0.0), atol=1e-8)


@SETTINGS
@given(poses(), poses(), betas)
def test_points_and_features_consistent(cMo_s, cMo_e, beta):
    pred = FeaturePredictor(CAM, P_O, cMo_s, cMo_e, beta)
    tau = 0.7 * beta
    P_c = pred.points(tau)
    assert P_c.shape == (3, 4)
    assert np.allclose(P_c, sm.transform_points(pred.pose(tau), P_O))
    assert np.allclose(pred.features(tau), CAM.project(P_c))
    assert pred.features(tau).shape == (2, 4)


def test_entry_is_not_the_end_pose():
    """The seed's literal eq. 7-8 would put the end pose at alpha = 0 (a jump to s* at entry)."""
    cMo_s, cMo_e = sm.transl(0.05, 0.0, 0.6), sm.transl(0.0, 0.0, 0.5)
    pred = FeaturePredictor(CAM, P_O, cMo_s, cMo_e, beta=0.4)
    assert np.abs(pred.features(0.0) - project(cMo_e)).max() > 10.0
    assert np.allclose(pred.features(0.0), project(cMo_s))


def test_known_midpoint():
    cMo_s = sm.transl(0.1, 0.0, 0.8)
    cMo_e = sm.transl(0.0, 0.0, 0.6) @ sm.rpy2tr(0.0, 0.0, 0.4)
    beta = 0.5
    pred = FeaturePredictor(CAM, P_O, cMo_s, cMo_e, beta)
    tau = beta * np.log(2.0)  # alpha = 1/2
    T = pred.pose(tau)
    assert np.allclose(T[:3, 3], [0.05, 0.0, 0.7])
    assert np.allclose(T[:3, :3], sm.rpy2tr(0.0, 0.0, 0.2)[:3, :3], atol=1e-12)


@pytest.mark.parametrize("beta", [0.0, -0.5, float("nan"), float("inf")])
def test_bad_beta_raises(beta):
    with pytest.raises(ModelError):
        FeaturePredictor(CAM, P_O, np.eye(4), np.eye(4), beta)


@SETTINGS
@given(poses(), poses(), betas, st.floats(0.0, 5.0))
def test_camera_line_moves_the_camera_centre_on_the_chord(cMo_s, cMo_e, beta, tau):
    """``camera-line``: the centre ``-Rᵀt`` on the chord, same rotation as the seed path,
    same ends."""
    seed = FeaturePredictor(CAM, P_O, cMo_s, cMo_e, beta)
    line = FeaturePredictor(CAM, P_O, cMo_s, cMo_e, beta, path="camera-line")
    T = line.pose(tau)
    a = line.alpha(tau)
    c_s, c_e = -cMo_s[:3, :3].T @ cMo_s[:3, 3], -cMo_e[:3, :3].T @ cMo_e[:3, 3]
    np.testing.assert_allclose(-T[:3, :3].T @ T[:3, 3], c_s + a * (c_e - c_s), atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], seed.pose(tau)[:3, :3], atol=1e-12)
    np.testing.assert_allclose(line.pose(0.0), cMo_s, atol=1e-12)
    assert line.chord_deviation_mm() < 1e-9


def test_seed_path_bends_the_camera_centre_when_it_turns():
    cMo_s = sm.se3(Rotation.from_rotvec([0, 0.6, 0]).as_matrix(), [0.1, 0.0, 0.7])
    cMo_e = sm.transl(0, 0, 0.5)
    assert FeaturePredictor(CAM, P_O, cMo_s, cMo_e, 0.4).chord_deviation_mm() > 5.0
