"""Tests of ebvs_hybrid.servo.vvs: pose recovery by virtual visual servoing, against the truth and
OpenCV's solvePnP; noisy data; failures raise VVSError."""

import time

import cv2
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from ebvs_hybrid.errors import EbvsError, VVSError
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.model.camera import PinholeCamera
from ebvs_hybrid.servo.vvs import estimate_pose, planar_initial_pose

SETTINGS = settings(max_examples=40, deadline=None)

CAM = PinholeCamera(fx=550.0, fy=550.0, cx=320.0, cy=240.0, width=640, height=480)
H = 0.06  # half side of the 0.12 m square target
P_O = np.array([[-H, H, H, -H], [-H, -H, H, H], [0.0, 0.0, 0.0, 0.0]])


@st.composite
def target_poses(draw, max_deg=40.0, margin=5.0):
    """cMo with the square at depth 0.3..1.5 m, tilted up to ``max_deg``, fully in view."""
    axis = np.array([draw(st.floats(-1, 1)) for _ in range(3)])
    n = np.linalg.norm(axis)
    assume(n > 1e-2)
    angle = np.deg2rad(draw(st.floats(0.0, max_deg)))
    Rm = Rotation.from_rotvec(axis / n * angle).as_matrix()
    Z = draw(st.floats(0.3, 1.5))
    u0 = draw(st.floats(100.0, 540.0))
    v0 = draw(st.floats(80.0, 400.0))
    t = CAM.backproject(np.array([[u0], [v0]]), Z).ravel()
    cMo = sm.se3(Rm, t)
    P_c = sm.transform_points(cMo, P_O)
    assume(np.all(P_c[2] > 0.05))
    uv = CAM.project(P_c)
    assume(np.all(CAM.border_margin(uv) > margin))
    return cMo


def image_of(cMo):
    return CAM.project(sm.transform_points(cMo, P_O))


def pose_close(A, B, atol):
    return np.allclose(A[:3, :3], B[:3, :3], atol=atol) and np.allclose(A[:3, 3], B[:3, 3], atol=atol)


def solvepnp(uv, flag):
    ok, rvec, tvec = cv2.solvePnP(
        P_O.T.astype(np.float64), uv.T.astype(np.float64).copy(), CAM.K, np.zeros(5), flags=flag
    )
    assert ok
    Rm, _ = cv2.Rodrigues(rvec)
    return sm.se3(Rm, tvec.ravel())


# ---------------------------------------------------------------- exact data


@SETTINGS
@given(target_poses())
def test_recovers_random_poses(cMo):
    est = estimate_pose(CAM, P_O, image_of(cMo))
    assert est.cMo.shape == (4, 4)
    assert pose_close(est.cMo, cMo, 1e-6)
    assert est.residual < 1e-6
    assert 1 <= est.iterations <= 200
    # the estimate is a rigid transform
    Rm = est.cMo[:3, :3]
    assert np.allclose(Rm.T @ Rm, np.eye(3), atol=1e-10) and np.linalg.det(Rm) > 0


@SETTINGS
@given(target_poses())
def test_agrees_with_opencv_solvepnp(cMo):
    uv = image_of(cMo)
    est = estimate_pose(CAM, P_O, uv)
    for flag in (cv2.SOLVEPNP_IPPE, cv2.SOLVEPNP_ITERATIVE):
        ref = solvepnp(uv, flag)
        assert pose_close(est.cMo, ref, 1e-5), flag


@SETTINGS
@given(target_poses(), st.lists(st.floats(-0.05, 0.05), min_size=6, max_size=6).map(np.array))
def test_converges_from_a_given_initial_pose(cMo, dxi):
    cMo0 = sm.exp_twist(dxi) @ cMo  # a few cm / degrees off
    assume(np.all(sm.transform_points(cMo0, P_O)[2] > 0.05))
    est = estimate_pose(CAM, P_O, image_of(cMo), cMo0=cMo0)
    assert pose_close(est.cMo, cMo, 1e-6)


def test_planar_initial_pose_is_exact_on_exact_data():
    cMo = sm.transl(0.03, -0.02, 0.7) @ sm.rpy2tr(0.3, -0.2, 0.5)
    assert pose_close(planar_initial_pose(CAM, P_O, image_of(cMo)), cMo, 1e-8)


def test_non_square_coplanar_target():
    """Six coplanar points on a tilted plane not through the object origin."""
    P = np.array([[-0.1, 0.05, 0.1, -0.05, 0.0, 0.08], [-0.04, -0.07, 0.06, 0.08, 0.0, -0.01], [0.0] * 6])
    oMplane = sm.transl(0.02, 0.01, 0.03) @ sm.rpy2tr(0.4, 0.2, -0.3)
    P = sm.transform_points(oMplane, P)
    cMo = sm.transl(-0.05, 0.04, 0.9) @ sm.rpy2tr(-0.2, 0.35, 1.0)
    uv = CAM.project(sm.transform_points(cMo, P))
    est = estimate_pose(CAM, P, uv)
    assert pose_close(est.cMo, cMo, 1e-6)


# ---------------------------------------------------------------- noisy data


@pytest.mark.parametrize("seed", range(8))
def test_pixel_noise_gives_small_reported_residual(seed):
    rng = np.random.default_rng(seed)
    cMo = sm.transl(rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), rng.uniform(0.4, 1.0)) @ sm.rpy2tr(
        *rng.uniform(-0.3, 0.3, size=3)
    )
    uv_true = image_of(cMo)
    uv = uv_true + rng.normal(scale=0.5, size=uv_true.shape)
    est = estimate_pose(CAM, P_O, uv)
    # the reported residual is the RMS reprojection error of the returned pose
    rms = np.sqrt(np.mean((CAM.project(sm.transform_points(est.cMo, P_O)) - uv) ** 2))
    assert est.residual == pytest.approx(rms, rel=1e-9, abs=1e-12)
    assert 0.0 < est.residual < 1.5
    # VVS minimises the reprojection error: no worse than the true pose
    rms_true = np.sqrt(np.mean((uv_true - uv) ** 2))
    assert est.residual <= rms_true + 1e-9
    # and the pose is still close to the truth
    assert np.allclose(est.cMo[:3, 3], cMo[:3, 3], atol=0.02)
    assert np.linalg.norm(Rotation.from_matrix(est.cMo[:3, :3].T @ cMo[:3, :3]).as_rotvec()) < np.deg2rad(5)


def test_max_residual_threshold_raises():
    rng = np.random.default_rng(3)
    uv = image_of(sm.transl(0.0, 0.0, 0.6)) + rng.normal(scale=3.0, size=(2, 4))
    est = estimate_pose(CAM, P_O, uv)
    assert est.residual > 0.5
    with pytest.raises(VVSError):
        estimate_pose(CAM, P_O, uv, max_residual=est.residual / 2)


# ---------------------------------------------------------------- impossible input


@pytest.mark.parametrize(
    "uv",
    [
        np.tile([[300.0], [200.0]], (1, 4)),  # all four image points identical
        np.zeros((2, 4)),
        np.array([[100.0, 200.0, 300.0, 400.0], [240.0, 240.0, 240.0, 240.0]]),  # collinear
        np.array([[100.0, 500.0, 100.0, 500.0], [100.0, 400.0, 400.0, 100.0]]),  # bow-tie
        np.array([[np.nan, 350.0, 350.0, 290.0], [210.0, 210.0, 270.0, 270.0]]),
        np.array([[290.0, 350.0, 350.0, 290.0], [210.0, np.inf, 270.0, 270.0]]),
    ],
    ids=["identical", "zeros", "collinear", "bowtie", "nan", "inf"],
)
def test_impossible_input_raises_vvs_error(uv):
    t0 = time.perf_counter()
    with pytest.raises(VVSError) as info:
        estimate_pose(CAM, P_O, uv)
    assert time.perf_counter() - t0 < 5.0  # fails fast, never hangs
    assert isinstance(info.value, ValueError) and isinstance(info.value, EbvsError)
    assert "\n" not in str(info.value)


def test_non_convergence_within_max_iter_raises():
    cMo = sm.transl(0.02, 0.01, 0.8) @ sm.rpy2tr(0.3, 0.2, 0.1)
    with pytest.raises(VVSError):
        estimate_pose(CAM, P_O, image_of(cMo), cMo0=sm.transl(0.0, 0.0, 0.8), max_iter=2)
