"""Tests of ebvs_hybrid.model.camera against hand values, OpenCV, finite differences and MVTB."""

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ebvs_hybrid.errors import EbvsError, ModelError
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.model.camera import PinholeCamera

SETTINGS = settings(max_examples=40, deadline=None)

CAM = PinholeCamera(fx=550.0, fy=550.0, cx=320.0, cy=240.0, width=640, height=480)
CAM_ANISO = PinholeCamera(fx=500.0, fy=420.0, cx=300.0, cy=210.0, width=640, height=480)


@st.composite
def points_in_front(draw, n_min=1, n_max=6):
    """(3, N) camera-frame points, depth 0.3..3 m, within a ~60 degree cone."""
    n = draw(st.integers(n_min, n_max))
    cols = []
    for _ in range(n):
        Z = draw(st.floats(0.3, 3.0))
        x = draw(st.floats(-0.6, 0.6))
        y = draw(st.floats(-0.45, 0.45))
        cols.append([x * Z, y * Z, Z])
    return np.array(cols, dtype=float).T


twist_st = st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6).map(np.array)


# ---------------------------------------------------------------- projection


def test_project_hand_computed():
    cam = PinholeCamera(fx=500.0, fy=400.0, cx=300.0, cy=200.0, width=640, height=480)
    P = np.array([[0.1, 0.0, -0.3], [-0.2, 0.0, 0.15], [2.0, 1.0, 0.5]])
    uv = cam.project(P)
    # u = fx X/Z + cx, v = fy Y/Z + cy
    assert uv.shape == (2, 3)
    assert np.allclose(uv[:, 0], [500 * 0.05 + 300, 400 * -0.1 + 200])  # (325, 160)
    assert np.allclose(uv[:, 0], [325.0, 160.0])
    assert np.allclose(uv[:, 1], [300.0, 200.0])
    assert np.allclose(uv[:, 2], [500 * -0.6 + 300, 400 * 0.3 + 200])


def test_K():
    assert np.array_equal(CAM_ANISO.K, [[500, 0, 300], [0, 420, 210], [0, 0, 1]])


@SETTINGS
@given(points_in_front(), st.sampled_from([CAM, CAM_ANISO]))
def test_project_matches_opencv(P, cam):
    img, _ = cv2.projectPoints(P.T.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), cam.K, np.zeros(5))
    assert np.allclose(cam.project(P), img.reshape(-1, 2).T, atol=1e-9)


@SETTINGS
@given(points_in_front())
def test_project_matches_mvtb(P):
    import machinevisiontoolbox as mvtb

    rho = 1e-5
    c = mvtb.CentralCamera(f=CAM.fx * rho, rho=rho, pp=(CAM.cx, CAM.cy), imagesize=(CAM.width, CAM.height))
    assert np.allclose(c.K, CAM.K)
    assert np.allclose(CAM.project(P), c.project_point(P), atol=1e-9)


@SETTINGS
@given(points_in_front(), st.sampled_from([CAM, CAM_ANISO]))
def test_normalized_and_backproject_round_trip(P, cam):
    uv = cam.project(P)
    xy = cam.normalized(uv)
    assert np.allclose(xy, P[:2] / P[2], atol=1e-12)
    assert np.allclose(cam.backproject(uv, P[2]), P, atol=1e-12)


# ---------------------------------------------------------------- interaction matrix


@SETTINGS
@given(points_in_front(), twist_st, st.sampled_from([CAM, CAM_ANISO]))
def test_interaction_matrix_finite_differences(P, v, cam):
    """Camera moving with twist v (camera frame): new camera pose in the old frame is
    exp_twist(v, dt), so points in the new frame are inv(exp_twist(v, dt)) P."""
    dt = 1e-6

    def uv_at(t):
        return cam.project(sm.transform_points(sm.inv(sm.exp_twist(v, t)), P)).T.reshape(-1)

    rate_fd = (uv_at(dt) - uv_at(-dt)) / (2 * dt)
    L = cam.interaction_matrix(cam.project(P), P[2])
    assert L.shape == (2 * P.shape[1], 6)
    scale = max(1.0, np.abs(rate_fd).max())
    assert np.allclose(L @ v, rate_fd, rtol=0, atol=1e-5 * scale)


def test_interaction_matrix_known_value_and_row_order():
    # a point on the optical axis at Z = 2: x = y = 0
    L = CAM_ANISO.interaction_matrix(np.array([[300.0], [210.0]]), 2.0)
    assert np.allclose(L, [[-250.0, 0, 0, 0, -500.0, 0], [0, -210.0, 0, 420.0, 0, 0]])
    # rows are u1, v1, u2, v2: the second point's u row sits at index 2
    uv = np.array([[300.0, 400.0], [210.0, 210.0]])
    L2 = CAM_ANISO.interaction_matrix(uv, np.array([2.0, 1.0]))
    x = (400.0 - 300.0) / 500.0
    assert np.allclose(L2[:2], L)
    assert np.allclose(L2[2], 500.0 * np.array([-1.0, 0, x, 0, -(1 + x * x), 0]))
    assert np.allclose(L2[3], 420.0 * np.array([0, -1.0, 0, 1.0, 0, -x]))


@SETTINGS
@given(points_in_front())
def test_interaction_matrix_matches_mvtb(P):
    import machinevisiontoolbox as mvtb

    rho = 1e-5
    c = mvtb.CentralCamera(f=CAM.fx * rho, rho=rho, pp=(CAM.cx, CAM.cy), imagesize=(CAM.width, CAM.height))
    uv = CAM.project(P)
    assert np.allclose(CAM.interaction_matrix(uv, P[2]), c.visjac_p(uv, P[2]), atol=1e-8)


def test_interaction_matrix_matches_mvtb_anisotropic():
    import machinevisiontoolbox as mvtb

    f = 5e-3
    c = mvtb.CentralCamera(
        f=f, rho=(f / CAM_ANISO.fx, f / CAM_ANISO.fy), pp=(CAM_ANISO.cx, CAM_ANISO.cy), imagesize=(640, 480)
    )
    assert np.allclose(c.K, CAM_ANISO.K)
    uv = np.array([[10.0, 300.0, 600.0], [50.0, 210.0, 470.0]])
    Z = np.array([0.5, 1.0, 2.5])
    assert np.allclose(CAM_ANISO.interaction_matrix(uv, Z), c.visjac_p(uv, Z), atol=1e-8)


def test_interaction_matrix_scalar_depth_broadcasts():
    uv = np.array([[100.0, 320.0, 500.0], [100.0, 240.0, 400.0]])
    assert np.allclose(CAM.interaction_matrix(uv, 0.8), CAM.interaction_matrix(uv, np.full(3, 0.8)))


# ---------------------------------------------------------------- border margin


def test_border_margin_sign():
    uv = np.array([[320.0, 5.0, 639.0, -3.0, 700.0, 320.0], [240.0, 240.0, 10.0, 240.0, 240.0, 490.0]])
    m = CAM.border_margin(uv)
    assert np.allclose(m, [240.0, 5.0, 1.0, -3.0, -60.0, -10.0])


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(fx=0.0), "camera.fx"),
        (dict(fx=-550.0), "camera.fx"),
        (dict(fy=-1.0), "camera.fy"),
        (dict(fx=float("nan")), "camera.fx"),
        (dict(fy=float("inf")), "camera.fy"),
        (dict(width=0), "camera.width"),
        (dict(height=0), "camera.height"),
        (dict(width=-640), "camera.width"),
        (dict(width=640.0), "camera.width"),
        (dict(cx=-1.0), "camera.cx"),
        (dict(cy=481.0), "camera.cy"),
    ],
)
def test_bad_intrinsics_raise_model_error(kwargs, field):
    base = dict(fx=550.0, fy=550.0, cx=320.0, cy=240.0, width=640, height=480)
    base.update(kwargs)
    with pytest.raises(ModelError) as info:
        PinholeCamera(**base)
    err = info.value
    assert isinstance(err, ValueError) and isinstance(err, EbvsError)
    msg = str(err)
    assert "\n" not in msg
    assert msg.startswith(field + ":")
    assert err.field == field


def test_good_intrinsics_accepted():
    cam = PinholeCamera(fx=1.0, fy=2.0, cx=0.0, cy=480.0, width=640, height=480)
    assert cam.width == 640
    PinholeCamera(fx=550.0, fy=550.0, cx=320.0, cy=240.0, width=np.int64(640), height=480)
