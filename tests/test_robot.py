"""Tests of ebvs_hybrid.model.robot: the PA-10 model against roboticstoolbox-python and finite
differences; the DLS inverse, resolved-rate control, IK and joint-limit margin."""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.model.model_files import pa10
from ebvs_hybrid.model.robot import DHRobot, dls_inverse

SETTINGS = settings(max_examples=30, deadline=None)

R = pa10()
# A camera mounted on the flange: 5 cm forward, 8 cm along z, tilted.
EMC = sm.transl(0.05, 0.0, 0.08) @ sm.rpy2tr(0.1, -0.2, np.pi / 2)


@st.composite
def joint_vectors(draw, shrink=0.95):
    lo, hi = R.qlim * shrink
    return np.array([draw(st.floats(float(a), float(b))) for a, b in zip(lo, hi)])


qdot_st = st.lists(st.floats(-1.0, 1.0), min_size=7, max_size=7).map(np.array)


@pytest.fixture(scope="module")
def rtb_robot():
    import roboticstoolbox as rtb

    links = [
        rtb.RevoluteDH(a=a, d=d, alpha=alpha, offset=off, qlim=R.qlim[:, i])
        for i, (a, d, alpha, off) in enumerate(R.dh)
    ]
    return rtb.DHRobot(links, name="pa10-ref")


def vee(W):
    return np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]]) / 2


# ---------------------------------------------------------------- model


def test_pa10_shapes_and_values():
    assert R.n == 7
    assert R.dh.shape == (7, 4)
    assert R.qlim.shape == (2, 7)
    assert np.all(R.qlim[0] < R.qlim[1])
    # stretched upright at q = 0: 0.317 + 0.45 + 0.48 + 0.07 m above the base
    T0 = R.fkine(np.zeros(7))
    assert np.allclose(T0[:3, 3], [0.0, 0.0, 1.317])
    assert np.allclose(T0[:3, :3], np.eye(3), atol=1e-12)
    assert R.link_poses(np.zeros(7)).shape == (8, 4, 4)


def test_bad_models_and_inputs_raise():
    with pytest.raises(ModelError):
        DHRobot("x", np.zeros((3, 3)), np.ones((2, 3)))
    with pytest.raises(ModelError):
        DHRobot("x", np.zeros((2, 4)), np.array([[0.0, 1.0], [1.0, 0.0]]))  # lower >= upper
    with pytest.raises(ModelError):
        DHRobot("x", np.full((2, 4), np.nan), np.array([[-1.0, -1.0], [1.0, 1.0]]))
    with pytest.raises(ModelError):
        R.fkine(np.zeros(6))


@SETTINGS
@given(joint_vectors())
def test_fkine_and_jacobians_match_rtb(rtb_robot, q):
    assert np.allclose(R.fkine(q), rtb_robot.fkine(q).A, atol=1e-12)
    assert np.allclose(R.jacob0(q), rtb_robot.jacob0(q), atol=1e-10)
    assert np.allclose(R.jacobe(q), rtb_robot.jacobe(q), atol=1e-10)


def test_link_poses_match_rtb(rtb_robot):
    q = np.array([0.3, -0.5, 1.1, 0.9, -2.0, 0.4, 1.5])
    T = R.link_poses(q)
    ref = rtb_robot.fkine_all(q)
    for i in range(8):
        assert np.allclose(T[i], ref[i].A, atol=1e-12)


def test_flange_poses_are_fkine_column_by_column():
    """The stacked forward kinematics (the batch's start check) against fkine: to rounding;
    the link transforms of many columns are those of each column, bit for bit."""
    Q = np.random.default_rng(4).uniform(R.qlim[0], R.qlim[1], size=(50, 7)).T
    T = R.flange_poses(Q)
    assert T.shape == (50, 4, 4)
    assert max(np.abs(T[j] - R.fkine(Q[:, j])).max() for j in range(50)) < 1e-14
    A = R.link_transforms(Q)
    assert all(np.array_equal(A[:, j], R.link_transforms(Q[:, j])) for j in range(50))


@SETTINGS
@given(joint_vectors())
def test_jacob0_finite_differences(q):
    eps = 1e-6
    J = R.jacob0(q)
    for i in range(7):
        dq = np.zeros(7)
        dq[i] = eps
        Tp, Tm = R.fkine(q + dq), R.fkine(q - dq)
        dp = (Tp[:3, 3] - Tm[:3, 3]) / (2 * eps)
        dR = (Tp[:3, :3] - Tm[:3, :3]) / (2 * eps)
        w = vee(dR @ R.fkine(q)[:3, :3].T)
        assert np.allclose(J[:3, i], dp, atol=1e-8)
        assert np.allclose(J[3:, i], w, atol=1e-8)


@SETTINGS
@given(joint_vectors(), qdot_st)
def test_jacobe_is_jacob0_in_flange_frame(q, qdot):
    wRe = R.fkine(q)[:3, :3]
    v0 = R.jacob0(q) @ qdot
    ve = R.jacobe(q) @ qdot
    assert np.allclose(wRe @ ve[:3], v0[:3], atol=1e-12)
    assert np.allclose(wRe @ ve[3:], v0[3:], atol=1e-12)


@SETTINGS
@given(joint_vectors(), qdot_st)
def test_jacobc_finite_differences(q, qdot):
    """Camera twist in the camera frame: log(wMc(q)^-1 wMc(q + eps qdot)) / eps."""
    eps = 1e-6

    def wMc(qq):
        return R.fkine(qq) @ EMC

    T0inv = sm.inv(wMc(q))
    fd = (sm.log_pose(T0inv @ wMc(q + eps * qdot)) - sm.log_pose(T0inv @ wMc(q - eps * qdot))) / (2 * eps)
    assert np.allclose(R.jacobc(q, EMC) @ qdot, fd, atol=1e-7)


def test_jacobc_with_identity_mount_is_jacobe():
    q = np.array([0.1, 0.4, -0.3, 1.2, 0.5, -0.7, 0.2])
    assert np.allclose(R.jacobc(q, np.eye(4)), R.jacobe(q))


# ---------------------------------------------------------------- DLS inverse / joint rates


@SETTINGS
@given(joint_vectors(), st.lists(st.floats(-0.5, 0.5), min_size=6, max_size=6).map(np.array))
def test_joint_rates_realise_the_camera_twist(q, v_c):
    J = R.jacobc(q, EMC)
    assume(np.linalg.svd(J, compute_uv=False)[-1] > 0.05)  # away from singularities
    qdot = R.joint_rates(q, v_c, EMC)
    assert qdot.shape == (7,)
    assert np.allclose(J @ qdot, v_c, atol=1e-10)
    # minimum-norm solution: no component in the null space of J
    null = np.linalg.svd(J)[2][-1]
    assert abs(null @ qdot) < 1e-9


@SETTINGS
@given(st.integers(0, 2**32 - 1))
def test_dls_inverse_is_pinv_when_well_conditioned(seed):
    rng = np.random.default_rng(seed)
    U, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    V, _ = np.linalg.qr(rng.normal(size=(7, 7)))
    s = rng.uniform(0.1, 3.0, size=6)
    J = U @ np.diag(s) @ V[:6]
    assert np.allclose(dls_inverse(J), np.linalg.pinv(J), atol=1e-10)
    assert np.allclose(J @ dls_inverse(J), np.eye(6), atol=1e-10)


@SETTINGS
@given(st.integers(0, 2**32 - 1), st.floats(0.0, 0.0199))
def test_dls_inverse_bounded_near_singularity(seed, s_min):
    rng = np.random.default_rng(seed)
    U, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    V, _ = np.linalg.qr(rng.normal(size=(7, 7)))
    s = np.concatenate([rng.uniform(0.5, 2.0, size=5), [s_min]])
    J = U @ np.diag(s) @ V[:6]
    Jd = dls_inverse(J, sigma_min=0.02, damping_max=0.05)
    assert np.all(np.isfinite(Jd))
    # the gain of the damped inverse never exceeds 1/sigma_min (pinv's would be 1/s_min)
    assert np.linalg.norm(Jd, 2) <= 1.0 / 0.02 + 1e-9
    # along the nearly singular direction it is damped, not inverted
    gain = np.linalg.norm(Jd @ U[:, -1])
    if s_min < 0.01:
        assert gain < 10.0  # pinv would give 1/s_min > 100
        if s_min > 0:
            assert gain < 0.25 / s_min
    # the well-conditioned directions are still (almost) inverted
    for k in range(5):
        assert np.allclose(J @ Jd @ U[:, k], U[:, k], atol=0.01)


def test_dls_inverse_exactly_singular_and_continuous():
    J = np.diag([1.0, 2.0, 0.5, 1.0, 1.0, 0.0])
    Jd = dls_inverse(J)
    assert np.all(np.isfinite(Jd))
    assert np.allclose(Jd[5, 5], 0.0)  # exactly singular direction gets zero gain
    # continuity across the switching point sigma_min: no jump in the inverse
    below = dls_inverse(np.diag([1, 1, 1, 1, 1, 0.02 - 1e-9]))
    above = dls_inverse(np.diag([1, 1, 1, 1, 1, 0.02 + 1e-9]))
    assert np.allclose(below, above, atol=1e-4)


# ---------------------------------------------------------------- IK


@settings(max_examples=15, deadline=None)
@given(joint_vectors(shrink=0.8), st.lists(st.floats(-0.15, 0.15), min_size=7, max_size=7).map(np.array))
def test_ikine_reaches_goal_from_nearby_start(q_goal, dq):
    assume(np.linalg.svd(R.jacobc(q_goal, EMC), compute_uv=False)[-1] > 0.05)
    T_goal = R.fkine(q_goal) @ EMC
    q = R.ikine(T_goal, q_goal + dq, eMc=EMC)
    assert np.allclose(R.fkine(q) @ EMC, T_goal, atol=1e-9)


def test_ikine_flange_goal():
    q_goal = np.array([0.2, 0.5, -0.4, 1.0, 0.3, -0.6, 0.1])
    T_goal = R.fkine(q_goal)
    q = R.ikine(T_goal, q_goal + 0.1)
    assert np.allclose(R.fkine(q), T_goal, atol=1e-9)


def test_ikine_unreachable_raises():
    far = sm.transl(5.0, 0.0, 0.0)  # well beyond the ~1.3 m reach
    with pytest.raises(ModelError):
        R.ikine(far, np.full(7, 0.3), max_iter=50)


# ---------------------------------------------------------------- limit margin


def test_limit_margin_sign_and_value():
    mid = R.qlim.mean(axis=0)
    half_range = (R.qlim[1] - R.qlim[0]) / 2
    assert R.limit_margin(mid) == pytest.approx(half_range.min())
    q = mid.copy()
    q[3] = R.qlim[1, 3] - 0.01
    assert R.limit_margin(q) == pytest.approx(0.01)
    q[3] = R.qlim[1, 3] + 0.2  # beyond the upper limit
    assert R.limit_margin(q) == pytest.approx(-0.2)
    q = mid.copy()
    q[1] = R.qlim[0, 1] - 0.05  # beyond the lower limit
    assert R.limit_margin(q) == pytest.approx(-0.05)
    assert R.limit_margin(R.qlim[0]) == pytest.approx(0.0)


def test_the_camera_chain_is_the_forward_product():
    """The one camera chain (a backward pass) against DHRobot's forward product of DH links:
    ``cMw = inv(fkine(q) eMc)`` and ``cJ = cVe eJe`` on random joints."""
    from ebvs_hybrid.model import geometry as sm
    from ebvs_hybrid.model.model_files import pa10

    r = pa10()
    eMc = sm.transl(0.01, -0.02, 0.06) @ sm.rpy2tr(0.1, -0.2, 0.3)
    rng = np.random.default_rng(7)
    for _ in range(50):
        q = rng.uniform(r.qlim[0], r.qlim[1])
        cMw, cJ = r.camera_chain(q, eMc)
        np.testing.assert_allclose(cMw, sm.inv(r.fkine(q) @ eMc), rtol=0, atol=1e-12)
        np.testing.assert_allclose(cJ, sm.twist_transform(sm.inv(eMc)) @ r.jacobe(q), rtol=0, atol=1e-12)


def test_the_camera_chain_kept_from_the_last_call_is_that_calls_bits():
    """DHRobot.camera_chain keeps its last call: the same joints and mount give that call's
    bits in new arrays (a caller writing into them changes nothing), other joints or another
    mount (-0.0 too) the chain computed afresh."""
    from ebvs_hybrid.jit.ops import NUMPY
    from ebvs_hybrid.model.robot import camera_chain as chain

    r = pa10()
    eMc = sm.transl(0.01, -0.02, 0.06) @ sm.rpy2tr(0.1, -0.2, 0.3)

    def fresh(q, e):
        cMe = sm.inv(e)
        R, p, cols = chain(NUMPY, r.links, (cMe[:3, :3].tolist(), cMe[:3, 3].tolist()), list(map(float, q)))
        return np.array(R), np.array(p), np.array(cols).T

    q = np.full(7, 0.3)
    first = r.camera_chain(q, eMc)
    first[0][:] = np.nan  # the caller's arrays are its own
    first[1][:] = np.nan
    again = r.camera_chain(q.copy(), eMc.copy())
    R, p, cJ = fresh(q, eMc)
    assert np.array_equal(again[0][:3, :3], R) and np.array_equal(again[0][:3, 3], p) and np.array_equal(again[1], cJ)
    for q2, e2 in ((q + 1e-9, eMc), (q, np.eye(4)), (q, eMc)):
        got = r.camera_chain(q2, e2)
        R, p, cJ = fresh(q2, e2)
        assert np.array_equal(got[0][:3, :3], R) and np.array_equal(got[1], cJ)
    zero, neg = np.zeros(7), -np.zeros(7)
    assert np.array_equal(r.camera_chain(neg, eMc)[1], fresh(neg, eMc)[2])
    assert np.array_equal(r.camera_chain(zero, eMc)[1], fresh(zero, eMc)[2])


def test_a_replaced_dh_table_is_not_answered_from_the_old_robots_caches():
    """dataclasses.replace passes the old robot's cache dict on: the new robot must compute
    its own link table and camera chain, and the old one keep its own."""
    import dataclasses

    r, q, eMc = pa10(), np.full(7, 0.2), np.eye(4)
    before = r.camera_chain(q, eMc)
    dh = r.dh.copy()
    dh[1, 1] += 0.05  # another link length
    r2 = dataclasses.replace(r, dh=dh)
    fresh = DHRobot(r.name, dh, r.qlim)
    for a, b in zip(r2.camera_chain(q, eMc), fresh.camera_chain(q, eMc)):
        np.testing.assert_array_equal(a, b)
    assert not np.allclose(r2.camera_chain(q, eMc)[0], before[0])
    for a, b in zip(r.camera_chain(q, eMc), before):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(r.fkine(q), DHRobot(r.name, r.dh, r.qlim).fkine(q))
