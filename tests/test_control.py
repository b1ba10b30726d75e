"""Tests of ebvs_hybrid.servo.control: the IBVS law v = -k L_hat^+ (s - s*) and the Interaction choice."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.model.camera import PinholeCamera
from ebvs_hybrid.servo.control import IBVSLaw, Interaction

SETTINGS = settings(max_examples=40, deadline=None)

CAM = PinholeCamera(fx=550.0, fy=550.0, cx=320.0, cy=240.0, width=640, height=480)
P_O = np.array([[-0.06, 0.06, 0.06, -0.06], [-0.06, -0.06, 0.06, 0.06], [0.0, 0.0, 0.0, 0.0]])
# desired pose: target 0.5 m ahead, slightly tilted (distinct depths)
CMO_STAR = sm.transl(0.01, -0.02, 0.5) @ sm.rpy2tr(0.15, -0.1, 0.2)
P_STAR = sm.transform_points(CMO_STAR, P_O)
S_STAR = CAM.project(P_STAR)
Z_STAR = P_STAR[2]
GAIN = 2.5

small_twists = st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6).map(np.array)


def law(kind=Interaction.CURRENT, gain=GAIN):
    return IBVSLaw(CAM, S_STAR, Z_STAR, gain=gain, interaction=kind)


def displaced(delta):
    """Features and depths seen by a camera moved by the twist ``delta`` from the desired pose."""
    P_c = sm.transform_points(sm.inv(sm.exp_twist(delta)) @ CMO_STAR, P_O)
    return CAM.project(P_c), P_c[2]


# ---------------------------------------------------------------- Interaction


@pytest.mark.parametrize(
    "text, member", [("current", Interaction.CURRENT), ("desired", Interaction.DESIRED), ("mean", Interaction.MEAN)]
)
def test_interaction_parsing(text, member):
    assert Interaction(text) is member
    assert member.value == text
    assert member == text  # a str enum
    assert law(text).interaction is member  # IBVSLaw accepts the string


@pytest.mark.parametrize("text", ["Current", "avg", "", "desired "])
def test_interaction_bad_string(text):
    with pytest.raises(ValueError):
        Interaction(text)
    with pytest.raises(ValueError):
        law(text)


def test_default_interaction_is_current():
    assert IBVSLaw(CAM, S_STAR, Z_STAR, gain=1.0).interaction is Interaction.CURRENT


# ---------------------------------------------------------------- the law


@pytest.mark.parametrize("kind", list(Interaction))
def test_zero_twist_at_the_goal(kind):
    v = law(kind).twist(S_STAR, Z_STAR)
    assert v.shape == (6,)
    assert np.allclose(v, 0.0, atol=1e-15)


def test_error_stacking():
    s = S_STAR + np.array([[1.0, 2.0, 3.0, 4.0], [-1.0, -2.0, -3.0, -4.0]])
    assert np.allclose(law().error(s), [1, -1, 2, -2, 3, -3, 4, -4])


@SETTINGS
@given(small_twists, st.sampled_from(list(Interaction)))
def test_error_rate_is_minus_gain_error_near_goal(delta_dir, kind):
    """Near s*, with s produced by a real camera displacement, L(s, Z) v = -k e to first order
    for all three interaction variants, and v = -k delta."""
    scale = 1e-4
    delta = scale * delta_dir
    s, Z = displaced(delta)
    ibvs = law(kind)
    e = ibvs.error(s)
    v = ibvs.twist(s, Z)
    L = CAM.interaction_matrix(s, Z)
    en = np.linalg.norm(e)
    # second-order remainder: relative error O(|delta|)
    assert np.linalg.norm(L @ v + GAIN * e) <= 1e-2 * en + 1e-12
    assert np.allclose(v, -GAIN * delta, atol=1e-2 * scale * max(1.0, np.abs(delta_dir).max()))


@SETTINGS
@given(small_twists)
def test_current_is_exact_projection(delta_dir):
    """For CURRENT, L v = -k P e exactly, P the orthogonal projector onto range(L(s, Z))."""
    s, Z = displaced(0.05 * delta_dir)
    rng = np.random.default_rng(0)
    s = s + rng.normal(scale=0.5, size=s.shape)  # pixel noise: e leaves range(L)
    ibvs = law(Interaction.CURRENT)
    L = CAM.interaction_matrix(s, Z)
    e = ibvs.error(s)
    Q, _ = np.linalg.qr(L)
    assert np.allclose(L @ ibvs.twist(s, Z), -GAIN * Q @ (Q.T @ e), atol=1e-9)


@SETTINGS
@given(small_twists)
def test_desired_uses_constant_matrix(delta_dir):
    s, Z = displaced(0.05 * delta_dir)
    ibvs = law(Interaction.DESIRED)
    v = ibvs.twist(s, Z)
    assert np.allclose(v, -GAIN * np.linalg.pinv(CAM.interaction_matrix(S_STAR, Z_STAR)) @ ibvs.error(s))
    # independent of the depths passed in
    assert np.allclose(ibvs.twist(s, 3.0 * Z), v)


@SETTINGS
@given(small_twists)
def test_mean_uses_average_matrix(delta_dir):
    s, Z = displaced(0.05 * delta_dir)
    ibvs = law(Interaction.MEAN)
    L_mean = 0.5 * (CAM.interaction_matrix(s, Z) + CAM.interaction_matrix(S_STAR, Z_STAR))
    assert np.allclose(ibvs.twist(s, Z), -GAIN * np.linalg.pinv(L_mean) @ ibvs.error(s))


def test_variants_differ_far_from_goal():
    s, Z = displaced(np.array([0.05, -0.04, 0.1, 0.2, -0.1, 0.4]))
    vs = [law(k).twist(s, Z) for k in Interaction]
    for a in range(3):
        for b in range(a + 1, 3):
            assert not np.allclose(vs[a], vs[b], atol=1e-6)


@pytest.mark.parametrize("kind", list(Interaction))
def test_twist_is_linear_in_gain(kind):
    s, Z = displaced(np.array([0.01, 0.0, -0.02, 0.03, 0.01, -0.05]))
    assert np.allclose(law(kind, gain=5.0).twist(s, Z), 2.0 * law(kind, gain=2.5).twist(s, Z))
