"""Tests of ebvs_hybrid.model.geometry against independent oracles (scipy expm, Slerp, spatialmath)."""

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation, Slerp

from ebvs_hybrid.model import geometry as sm

SETTINGS = settings(max_examples=40, deadline=None)

finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
vec3 = st.tuples(finite, finite, finite).map(np.array)


@st.composite
def rotations(draw, max_angle=np.pi):
    axis = draw(vec3)
    n = np.linalg.norm(axis)
    if n < 1e-3:
        axis, n = np.array([0.0, 0.0, 1.0]), 1.0
    angle = draw(st.floats(0.0, max_angle))
    return Rotation.from_rotvec(axis / n * angle).as_matrix()


@st.composite
def poses(draw, max_angle=np.pi, scale=2.0):
    R = draw(rotations(max_angle))
    t = draw(vec3) * scale
    return sm.se3(R, t)


@st.composite
def twists(draw, max_angle=3.0):
    """Twists [v; w] whose rotation angle ||w|| is below ``max_angle``."""
    v = draw(vec3) * 2.0
    axis = draw(vec3)
    n = np.linalg.norm(axis)
    if n < 1e-3:
        axis, n = np.array([1.0, 0.0, 0.0]), 1.0
    angle = draw(st.floats(0.0, max_angle))
    return np.concatenate([v, axis / n * angle])


def hat(xi):
    """4x4 twist matrix [[skew(w), v], [0, 0]] built independently of the library."""
    v, w = np.asarray(xi[:3]), np.asarray(xi[3:])
    X = np.zeros((4, 4))
    X[:3, :3] = [[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]
    X[:3, 3] = v
    return X


# ---------------------------------------------------------------- se3 / inv / skew


@SETTINGS
@given(poses())
def test_inv_round_trip(T):
    Ti = sm.inv(T)
    assert np.allclose(Ti @ T, np.eye(4), atol=1e-12)
    assert np.allclose(T @ Ti, np.eye(4), atol=1e-12)
    assert np.allclose(sm.inv(Ti), T, atol=1e-12)
    assert np.allclose(Ti, np.linalg.inv(T), atol=1e-12)


@SETTINGS
@given(rotations(), vec3)
def test_se3_layout(R, t):
    T = sm.se3(R, t)
    assert T.shape == (4, 4)
    assert np.array_equal(T[:3, :3], R)
    assert np.array_equal(T[:3, 3], t)
    assert np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0])
    # se3 of a list / column vector
    assert np.array_equal(sm.se3(R, list(t)), T)
    assert np.array_equal(sm.se3(R, t.reshape(3, 1)), T)


def test_transl():
    T = sm.transl(0.1, -0.2, 0.3)
    assert np.array_equal(T[:3, :3], np.eye(3))
    assert np.array_equal(T[:3, 3], [0.1, -0.2, 0.3])


@SETTINGS
@given(vec3, vec3)
def test_skew_is_cross_product(w, x):
    S = sm.skew(w)
    assert np.allclose(S @ x, np.cross(w, x), atol=1e-14)
    assert np.allclose(S, -S.T)


@SETTINGS
@given(poses(), st.lists(vec3, min_size=1, max_size=5))
def test_transform_points_matches_homogeneous(T, pts):
    P = np.column_stack(pts)
    Ph = np.vstack([P, np.ones(P.shape[1])])
    assert np.allclose(sm.transform_points(T, P), (T @ Ph)[:3], atol=1e-12)


# ---------------------------------------------------------------- exp / log


@SETTINGS
@given(twists(max_angle=3.1), st.floats(0.01, 2.0))
def test_exp_twist_matches_expm(xi, dt):
    expected = scipy.linalg.expm(hat(xi) * dt)
    assert np.allclose(sm.exp_twist(xi, dt), expected, atol=1e-9)


def test_exp_twist_small_rotation_branch():
    # angle below the 1e-9 switch: the series branch must still agree with expm
    xi = np.array([0.3, -0.2, 0.5, 1e-11, -2e-11, 3e-11])
    assert np.allclose(sm.exp_twist(xi, 1.0), scipy.linalg.expm(hat(xi)), atol=1e-12)
    # pure rotation: no translation
    T = sm.exp_twist([0, 0, 0, 0, 0, np.pi / 2])
    assert np.allclose(T[:3, 3], 0)
    assert np.allclose(T[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)


@SETTINGS
@given(twists(max_angle=3.0))
def test_log_pose_inverts_exp_twist(xi):
    assert np.allclose(sm.log_pose(sm.exp_twist(xi)), xi, atol=1e-8)


@SETTINGS
@given(poses(max_angle=3.0))
def test_exp_twist_inverts_log_pose(T):
    assert np.allclose(sm.exp_twist(sm.log_pose(T)), T, atol=1e-9)


@pytest.mark.parametrize("theta", [1e-2, 1e-3, 1e-4, 3e-5, 1e-5, 1e-6, 1e-7, 3e-8, 1e-8, 5e-9])
def test_exp_log_small_rotations_keep_full_precision(theta):
    """Regression: 1 - cos θ cancels at small θ; both maps must stay accurate to ~1e-13
    (the former formulas lost up to 8 digits for θ in 1e-8..1e-4)."""
    rng = np.random.default_rng(int(-np.log10(theta) * 10))
    for _ in range(30):
        axis = rng.normal(size=3)
        xi = np.concatenate([rng.normal(size=3), theta * axis / np.linalg.norm(axis)])
        T = scipy.linalg.expm(hat(xi))
        assert np.allclose(sm.exp_twist(xi), T, rtol=0, atol=1e-13)
        assert np.allclose(sm.log_pose(T), xi, rtol=0, atol=1e-13)


def test_log_pose_identity_and_translation():
    assert np.allclose(sm.log_pose(np.eye(4)), 0)
    assert np.allclose(sm.log_pose(sm.transl(1, 2, 3)), [1, 2, 3, 0, 0, 0])


# ---------------------------------------------------------------- twist_transform


@SETTINGS
@given(poses(), twists(max_angle=2.0))
def test_twist_transform_is_adjoint(aMb, xi_b):
    """aMb exp(xi_b) bMa == exp(aVb xi_b): the same rigid motion expressed in frame a."""
    aVb = sm.twist_transform(aMb)
    lhs = aMb @ sm.exp_twist(xi_b) @ sm.inv(aMb)
    assert np.allclose(lhs, sm.exp_twist(aVb @ xi_b), atol=1e-9)
    # and as matrices: hat(aVb xi) == aMb hat(xi) aMb^-1
    assert np.allclose(hat(aVb @ xi_b), aMb @ hat(xi_b) @ sm.inv(aMb), atol=1e-12)


@SETTINGS
@given(poses(), poses(), twists(max_angle=2.0))
def test_twist_transform_finite_differences(wMb, bMa, xi_b):
    """Frame b moves with body twist xi_b; frame a is rigidly attached (bMa fixed).
    Then wMa(t) = wMb exp(t xi_b) bMa, and a's body twist, found by central finite
    differences of log(wMa(0)^-1 wMa(t)), is xi_a = aVb xi_b with aVb = twist_transform(inv(bMa))."""
    dt = 1e-6
    wMa0 = wMb @ bMa

    def body_disp(t):
        wMa = wMb @ sm.exp_twist(xi_b, t) @ bMa
        return sm.log_pose(sm.inv(wMa0) @ wMa)

    xi_a_fd = (body_disp(dt) - body_disp(-dt)) / (2 * dt)
    aVb = sm.twist_transform(sm.inv(bMa))
    assert np.allclose(aVb @ xi_b, xi_a_fd, atol=1e-6)


@SETTINGS
@given(poses(), poses())
def test_twist_transform_composes_and_inverts(aMb, bMc):
    assert np.allclose(sm.twist_transform(aMb) @ sm.twist_transform(bMc), sm.twist_transform(aMb @ bMc), atol=1e-12)
    assert np.allclose(sm.twist_transform(sm.inv(aMb)), np.linalg.inv(sm.twist_transform(aMb)), atol=1e-9)


def test_twist_transform_pure_translation():
    # frame b sits 1 m along x of a; a rotation about b's z seen from a adds a linear
    # velocity of the a origin: v_a = t x w = [1,0,0] x [0,0,1] = [0,-1,0]
    V = sm.twist_transform(sm.transl(1.0, 0.0, 0.0))
    assert np.allclose(V @ [0, 0, 0, 0, 0, 1], [0, -1, 0, 0, 0, 1])


# ---------------------------------------------------------------- interpolate


@SETTINGS
@given(poses(), poses())
def test_interpolate_endpoints(T0, T1):
    assert np.allclose(sm.interpolate(T0, T1, 0.0), T0, atol=1e-12)
    assert np.allclose(sm.interpolate(T0, T1, 1.0), T1, atol=1e-12)


@SETTINGS
@given(poses(max_angle=3.0), poses(max_angle=3.0), st.floats(0.0, 1.0))
def test_interpolate_matches_slerp_and_lerp(T0, T1, a):
    T = sm.interpolate(T0, T1, a)
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix([T0[:3, :3], T1[:3, :3]]))
    assert np.allclose(T[:3, :3], slerp([a]).as_matrix()[0], atol=1e-12)
    assert np.allclose(T[:3, 3], (1 - a) * T0[:3, 3] + a * T1[:3, 3], atol=1e-12)
    assert np.array_equal(T[3], [0, 0, 0, 1])


def test_interpolate_midpoint_known_value():
    T0 = np.eye(4)
    T1 = sm.transl(2.0, 0.0, -4.0) @ sm.rpy2tr(0.0, 0.0, np.pi / 2)
    T = sm.interpolate(T0, T1, 0.5)
    assert np.allclose(T[:3, 3], [1.0, 0.0, -2.0])
    assert np.allclose(T[:3, :3], Rotation.from_euler("z", np.pi / 4).as_matrix(), atol=1e-12)


@pytest.mark.parametrize("shape", [(5,), (3, 2), (1,), (0,)])
def test_interpolate_array_alpha_shape(shape):
    T0 = sm.transl(0, 0, 1)
    T1 = sm.transl(1, 0, 0) @ sm.rpy2tr(0.3, -0.2, 0.1)
    alpha = np.linspace(0.0, 1.0, int(np.prod(shape))).reshape(shape)
    out = sm.interpolate(T0, T1, alpha)
    assert out.shape == shape + (4, 4)
    for idx in np.ndindex(shape):
        assert np.allclose(out[idx], sm.interpolate(T0, T1, float(alpha[idx])), atol=1e-12)


def test_interpolate_scalar_returns_4x4():
    assert sm.interpolate(np.eye(4), sm.transl(1, 0, 0), 0.25).shape == (4, 4)
    assert sm.interpolate(np.eye(4), sm.transl(1, 0, 0), np.float64(0.25)).shape == (4, 4)


# ---------------------------------------------------------------- rpy


angles = st.floats(-np.pi + 1e-3, np.pi - 1e-3)


@SETTINGS
@given(angles, st.floats(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3), angles)
def test_rpy_round_trip(roll, pitch, yaw):
    T = sm.rpy2tr(roll, pitch, yaw)
    assert np.allclose(T[:3, 3], 0)
    assert np.allclose(sm.tr2rpy(T), [roll, pitch, yaw], atol=1e-9)


@SETTINGS
@given(angles, st.floats(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3), angles)
def test_rpy2tr_is_zyx(roll, pitch, yaw):
    """Rz(yaw) Ry(pitch) Rx(roll), checked against elementary rotations and spatialmath."""

    def rx(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])

    def ry(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])

    def rz(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])

    R = sm.rpy2tr(roll, pitch, yaw)[:3, :3]
    assert np.allclose(R, rz(yaw) @ ry(pitch) @ rx(roll), atol=1e-12)
    import spatialmath.base as smb

    assert np.allclose(R, smb.rpy2r(roll, pitch, yaw, order="zyx"), atol=1e-12)


# ---------------------------------------------------------------- flange and camera twists
def test_flange_twist_is_the_base_frame_jacobian_of_the_joint_rates():
    """Oracle: roboticstoolbox's DHRobot.jacob0 for the same DH table; q̇ = cJ⁺ v_c."""
    import roboticstoolbox as rtb

    from ebvs_hybrid import load_scenario

    sc = load_scenario("paper-5.1")
    rob = rtb.DHRobot([rtb.RevoluteDH(a=a, d=d, alpha=al, offset=off) for a, d, al, off in sc.robot.dh])
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = sc.q0 + rng.normal(0, 0.2, 7)
        v_c = rng.normal(0, 0.1, 6)
        qd = sc.robot.joint_rates(q, v_c, sc.eMc)
        wMc = sc.robot.fkine(q) @ sc.eMc
        np.testing.assert_allclose(sm.flange_twist(wMc, sc.eMc, v_c), rob.jacob0(q) @ qd, atol=1e-12)


@given(poses(), poses(), twists())
@SETTINGS
def test_camera_twist_inverts_flange_twist(wMc, eMc, v):
    np.testing.assert_allclose(sm.camera_twist(wMc, eMc, sm.flange_twist(wMc, eMc, v)), v, atol=1e-12)


def test_chord_distance_of_points_on_the_segment_is_zero():
    a, b = np.array([0.0, 1.0, 2.0]), np.array([1.0, -1.0, 0.5])
    P = a + np.linspace(0, 1, 7)[:, None] * (b - a)
    assert sm.chord_distance(P, a, b) < 1e-15
    assert sm.chord_distance(np.array([b + [0.0, 0.0, 0.3]]), a, b) == pytest.approx(
        0.3 * np.sqrt(1 - 1.5**2 / 7.25), rel=1e-12
    )
