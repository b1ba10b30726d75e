"""The fast paths under the engines (issue 4): the compiled VVS step, the vectorised
prediction parameters and the batch helpers give the reference numbers (VVS: the same fixed
point as the pinv loop, to rounding) and, vectorised, the same bits as one at a time (which is
what keeps the batch engine equal to the single runs). The compiled column and lane loops are
tested in test_runtime.py and test_c_source.py."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ebvs_hybrid import load_scenario
from ebvs_hybrid.errors import VVSError
from ebvs_hybrid.hybrid.automaton import Automaton
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.servo import path_params, vvs
from ebvs_hybrid.servo.prediction import FeaturePredictor

# The C path itself: the kernels compiled by the C compiler (tests/conftest.py).
pytestmark = pytest.mark.compiled_c


def _images(n, seed=0, spread=0.12):
    sc = load_scenario("paper-5.1")
    aut = Automaton(sc, "predict")
    cam, P_o, cMo_end = aut.camera_model, sc.P_o, aut.cMo_end()
    rng = np.random.default_rng(seed)
    uvs = [cam.project(sm.transform_points(sm.exp_twist(rng.normal(0, spread, 6)) @ cMo_end, P_o)) for _ in range(n)]
    return cam, P_o, cMo_end, uvs


def _reference(cam, P_o, uv, cMo0):
    return vvs._vvs(cam, P_o, uv, np.array(cMo0, dtype=float), 1.0, 200, 1e-10, 5.0)


def test_compiled_vvs_is_the_pinv_loop_to_rounding():
    cam, P_o, cMo_end, uvs = _images(120)
    outcomes = set()
    for uv in uvs:
        try:
            ref = _reference(cam, P_o, uv, cMo_end)
        except VVSError as exc:
            with pytest.raises(VVSError) as info:
                vvs.estimate_pose(cam, P_o, uv, cMo0=cMo_end)
            # the same failure at the same iteration (the |v| of a non-convergence may differ in its digits)
            assert str(info.value).split("(|v|")[0] == str(exc).split("(|v|")[0]
            outcomes.add("fail")
            continue
        est = vvs.estimate_pose(cam, P_o, uv, cMo0=cMo_end)
        assert np.abs(est.cMo - ref.cMo).max() < 1e-12
        assert est.iterations == ref.iterations
        assert est.residual == pytest.approx(ref.residual, abs=1e-9)
        outcomes.add("ok")
    assert outcomes == {"ok", "fail"}


def test_estimate_poses_is_estimate_pose_bit_for_bit():
    cam, P_o, cMo_end, uvs = _images(80, seed=1)
    uvs[3] = uvs[3].copy()
    uvs[3][0, 1] = np.nan  # a non-finite image fails
    U = np.stack([uv.ravel() for uv in uvs], axis=1)
    T, ok = vvs.estimate_poses(cam, P_o, U, cMo_end)
    assert not ok[3] and ok.sum() > 40 and not ok.all()
    for i, uv in enumerate(uvs):
        try:
            est = vvs.estimate_pose(cam, P_o, uv, cMo0=cMo_end)
        except VVSError:
            assert not ok[i]
            continue
        assert ok[i] and np.array_equal(est.cMo, T[i])


def test_vvs_step_virtual_machines_give_the_compiled_bits(monkeypatch):
    """Without a compiler: CasADi's virtual machine (one image) and NumpyVM (many) give the
    compiled step's bits."""
    cam, P_o, cMo_end, uvs = _images(30, seed=2)
    fast = vvs.VVSStep.get(4)
    monkeypatch.setenv("EBVS_JIT", "0")
    slow = vvs.VVSStep(4)
    assert slow.compiled is None and slow.column_loop is None
    m = len(uvs)
    T0 = np.repeat(vvs._T_to_vec(cMo_end)[:, None], m, axis=1)
    ins = [
        T0,
        np.stack([uv.ravel() for uv in uvs], axis=1),
        np.repeat(P_o.ravel()[:, None], m, axis=1),
        np.repeat(np.array([cam.fx, cam.fy, cam.cx, cam.cy])[:, None], m, axis=1),
        np.ones((1, m)),
    ]
    cols = np.arange(m)
    a, b = fast.columns(ins, cols), slow.columns(ins, cols)
    assert all(np.array_equal(x, y, equal_nan=True) for x, y in zip(a, b))
    for i in range(m):
        for k in (fast, slow):
            k.T[:], k.pd[:], k.Po[:], k.cam[:], k.gain[0] = ins[0][:, i], ins[1][:, i], ins[2][:, i], ins[3][:, i], 1.0
            k.ev()
        assert np.array_equal(fast.Tn, slow.Tn) and np.array_equal(fast.flags, slow.flags)
        assert np.array_equal(fast.Tn, a[0][:, i]) and np.array_equal(fast.flags, a[1][:, i])


def test_goal_pose_is_computed_once_and_copied():
    sc = load_scenario("paper-5.2")
    a, b = Automaton(sc, "predict"), Automaton(sc, "predict")
    Ta, Tb = a.cMo_end(), b.cMo_end()
    assert np.array_equal(Ta, Tb) and Ta is not Tb
    ref = vvs.estimate_pose(a.camera_model, sc.P_o, sc.s_star).cMo
    assert np.array_equal(Ta, ref)


def test_prediction_params_vectorised_are_the_single_path_bits_and_scipys_values():
    rng = np.random.default_rng(0)
    m = 400
    E = sm.se3(Rotation.random(random_state=7).as_matrix(), [0.0, 0.01, 0.5])
    S = np.stack([sm.se3(Rotation.random(random_state=100 + i).as_matrix(), rng.normal(size=3)) for i in range(m)])
    S[0] = E  # no rotation
    S[1, :3, :3] = E[:3, :3] @ Rotation.from_rotvec([0.0, 0.0, np.pi - 1e-7]).as_matrix()
    S[2, :3, :3] = E[:3, :3] @ Rotation.from_rotvec([1e-13, 0.0, 0.0]).as_matrix()
    cam = load_scenario("paper-5.1").camera
    P_o = load_scenario("paper-5.1").P_o
    PP = path_params.prediction_params(S, E)
    for i in range(m):
        p = path_params.predictor_params(FeaturePredictor(cam, P_o, S[i], E, 0.4))
        assert np.array_equal(p, PP[:, i])
        Rs, Re = Rotation.from_matrix(S[i, :3, :3]), Rotation.from_matrix(E[:3, :3])
        w = (Rs.inv() * Re).as_rotvec()
        ang = np.linalg.norm(w)
        np.testing.assert_allclose(p[:9], Rs.as_matrix().ravel(), atol=1e-14)
        assert p[12] == pytest.approx(ang, abs=1e-12)
        np.testing.assert_allclose(p[9:12] * p[12], w, atol=1e-12)
        np.testing.assert_allclose(p[13:16], S[i, :3, 3], atol=0)
        np.testing.assert_allclose(p[16:19], E[:3, 3] - S[i, :3, 3], atol=0)
    assert PP[12, 0] == 0.0 and PP[9:12, 0].tolist() == [1.0, 0.0, 0.0]


# ------------------------------------------------------------------- batch helpers
def test_masked_row_sums_are_numpys_sums():
    from ebvs_hybrid.engines.sampled.batch import masked_row_sums

    rng = np.random.default_rng(4)
    for K in (2, 9, 61, 700, 5000):
        x = np.diff(np.arange(K) * 0.04)
        mask = rng.random((40, K - 1)) < rng.random((40, 1))
        mask[0] = False
        got = masked_row_sums(x, mask)
        assert [float(g) for g in got] == [float(np.sum(x[m])) for m in mask]


def test_spawned_normals_are_the_seed_sequence_children():
    from ebvs_hybrid.scenario.perturbation import _child_state_words, _spawned_normals

    for seed in (0, 7, 2**33 + 5, 2**64 + 11):
        kids = np.random.SeedSequence(seed).spawn(60)
        assert np.array_equal(_child_state_words(seed, 60), np.array([c.generate_state(4, np.uint64) for c in kids]))
        assert np.array_equal(
            _spawned_normals(seed, 60, 7), np.array([np.random.default_rng(c).normal(0.0, 1.0, 7) for c in kids])
        )


def test_the_element_by_element_hold_reset_is_the_same_for_one_run_and_many():
    """The base-frame hold reset (robot.rotations, geometry.flange_twists) gives one run the
    bits it has in a batch, and the matrix form (fkine, flange_twist) to rounding."""
    sc = load_scenario("paper-5.1")
    rng = np.random.default_rng(0)
    Q = sc.q0[:, None] + rng.normal(0, 0.3, (7, 40))
    V = rng.normal(0, 0.1, (6, 40))
    many = sm.flange_twists(sm.compose_rotations(sc.robot.rotations(Q), sc.eMc[:3, :3]), sc.eMc, V)
    for i in range(40):
        one = sm.flange_twists(
            sm.compose_rotations(sc.robot.rotations(Q[:, i : i + 1]), sc.eMc[:3, :3]), sc.eMc, V[:, i : i + 1]
        )
        assert np.array_equal(one[:, 0], many[:, i])
        np.testing.assert_allclose(
            many[:, i], sm.flange_twist(sc.robot.fkine(Q[:, i]) @ sc.eMc, sc.eMc, V[:, i]), rtol=0, atol=1e-14
        )
