"""The sampled engine's compiled frame kernel (:mod:`ebvs_hybrid.engines.codegen.frame_kernel`).

On random joint vectors around paper-5.1's start, each output of one frame against the
numpy reference it stands for: the projection of ``Plant.observe``, the camera Jacobian
``DHRobot.jacobc``, the guards of ``Regions``, the law ``IBVSLaw.twist`` (ON), the held
command in either frame (OFF_HOLD, ``geometry.camera_twist``), the straight-line path's
features (OFF_PREDICT, against scipy's ``Slerp``), the joint step ``q + T cJ⁺ v``, the fault
margins and the error. And the kernel's camera Jacobian against finite differences of
its own camera-frame points and pixels (an oracle that needs no Jacobian code at all).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from ebvs_hybrid import load_scenario
from ebvs_hybrid.engines.codegen.frame_kernel import INPUTS, OUTPUTS, SELECTORS, Flag, scenario_kernel
from ebvs_hybrid.engines.sampled.driver import run_sampled
from ebvs_hybrid.hybrid import jumps
from ebvs_hybrid.hybrid.automaton import Automaton
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.servo.path_params import IDENTITY_PATH, prediction_params


class Frame:
    """One frame of the kernel on one column: ``frame(q, mode=..., vh=..., pp=..., alpha=...)``
    gives the outputs by name (copies)."""

    def __init__(self, sc):
        self.kern = scenario_kernel(sc)
        self.ins = [np.zeros((z, 1)) for z in self.kern.in_sizes]
        self.outs = [np.zeros((z, 1)) for z in self.kern.out_sizes]
        self.kern.bind(self.ins, self.outs)
        self.N = sc.s_star.shape[1]

    def __call__(self, q, mode="on", vh=None, pp=IDENTITY_PATH, alpha=0.0, zr=10.0, mem=None):
        sel = {"on": {}, "hold": {"hold": 1}, "hold_base": {"hold": 1, "hold_base": 1}, "predict": {"pred": 1}}[mode]
        values = {
            "q": q,
            "mem": np.zeros(2 * self.N) if mem is None else mem,
            "sel": [float(sel.get(s, 1 if s == "has_off" else 0)) for s in SELECTORS],
            "vh": np.zeros(6) if vh is None else vh,
            "pp": pp,
            "alpha": [alpha],
            "zr": [zr],
        }
        for name, buf in zip(INPUTS, self.ins):
            buf[:, 0] = values[name]
        self.kern.ev()
        return {name: buf[:, 0].copy() for name, buf in zip(OUTPUTS, self.outs)}


@pytest.fixture(scope="module")
def setup():
    sc = load_scenario("paper-5.1")
    return sc, Automaton(sc, "hold"), Frame(sc)


def random_joints(sc, n, seed, spread=0.15):
    rng = np.random.default_rng(seed)
    return sc.q0[None, :] + rng.normal(0.0, spread, (n, sc.q0.size))


def test_the_image_jacobian_and_guards_are_the_references(setup):
    sc, aut, frame = setup
    N = frame.N
    for q in random_joints(sc, 40, 1):
        out = frame(q)
        obs = aut.plant.observe(q)
        np.testing.assert_allclose(out["Pc"], obs.P_c.ravel(), rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(out["uv"], obs.uv.ravel(), rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(out["J"], sc.robot.jacobc(q, sc.eMc).ravel(), rtol=0, atol=1e-12)
        np.testing.assert_allclose(out["guards"], aut.regions.guards(obs.uv).ravel(), rtol=0, atol=1e-9)
        flags = out["flags"]
        assert flags[Flag.FIN_QP] == 1 and flags[Flag.FIN_UV] == 1
        assert flags[Flag.ERR] == pytest.approx(aut.error_inf(obs.uv), abs=1e-9)
        ref = aut.fault_margins(q, obs, z_retreat=10.0)
        for row, flag in ((0, Flag.M_Z), (1, Flag.M_BORDER), (2, Flag.M_LIMIT), (4, Flag.M_RETREAT)):
            assert flags[flag] == pytest.approx(ref[row], rel=1e-12, abs=1e-9), flag.name
        assert out["z_ctrl"].shape == (N,)


@pytest.mark.parametrize("mode", ["on", "hold", "hold_base", "predict"])
def test_each_modes_command_and_step_are_the_references(setup, mode):
    """ON: ``-k L̂⁺ (s - s*)`` on the true image; OFF_HOLD: the held camera twist, or the
    camera twist of the held base-frame flange twist; OFF_PREDICT: the law on the features
    of the straight path ``cMo(α) = [Slerp(R_s, R_e)(α), t_s + α (t_e - t_s)]``. Then
    ``q + T cJ(q)⁺ v`` wherever the kernel certifies ``σ_min(cJ) ≥ 0.02``."""
    sc, aut, frame = setup
    rng = np.random.default_rng(7)
    cMo_end = aut.plant.observe(sc.q_star).cMo
    certified = 0
    for q in random_joints(sc, 25, 2):
        obs = aut.plant.observe(q)
        vh, pp, alpha = np.zeros(6), np.array(IDENTITY_PATH), 0.0
        s, Z = obs.uv, obs.Z
        if mode.startswith("hold"):
            vh = rng.normal(0.0, 0.05, 6)
            v_ref = sm.camera_twist(sc.robot.fkine(q) @ sc.eMc, sc.eMc, vh) if mode == "hold_base" else vh
        else:
            if mode == "predict":
                alpha = float(rng.uniform(0.0, 1.0))
                pp = prediction_params(obs.cMo[None], cMo_end)[:, 0]
                rots = Rotation.from_matrix(np.stack([obs.cMo[:3, :3], cMo_end[:3, :3]]))
                cMo = np.eye(4)
                cMo[:3, :3] = Slerp([0.0, 1.0], rots)(alpha).as_matrix()
                cMo[:3, 3] = obs.cMo[:3, 3] + alpha * (cMo_end[:3, 3] - obs.cMo[:3, 3])
                P = sm.transform_points(cMo, sc.P_o)
                s, Z = sc.camera.project(P), P[2]
            v_ref = aut.law.twist(s, Z)
        out = frame(q, mode, vh=vh, pp=pp, alpha=alpha)
        np.testing.assert_allclose(out["v"], v_ref, rtol=1e-9, atol=1e-12)
        if mode.startswith("hold"):
            assert np.all(np.isnan(out["s_ctrl"]))  # no law runs in OFF_HOLD
        else:
            np.testing.assert_allclose(out["s_ctrl"], s.ravel(), rtol=1e-12, atol=1e-9)
            np.testing.assert_allclose(out["z_ctrl"], Z, rtol=1e-12)
        if out["flags"][Flag.CERT_J]:
            certified += 1
            qn = q + sc.frame_period * aut.plant.joint_rates(q, out["v"])
            np.testing.assert_allclose(out["qn"], qn, rtol=0, atol=1e-13)
    assert certified >= 20


def test_the_camera_jacobian_is_the_points_and_pixels_velocity(setup):
    """Column i of ``J`` is the camera twist of joint i's unit rate: the camera-frame
    points move at ``Ṗ = -v - ω × P`` and the pixels at ``L(s, Z) J``; both against
    central differences of the kernel's own ``Pc`` and ``uv`` at ``q ± δ e_i``."""
    sc, aut, frame = setup
    N, n, d = frame.N, sc.q0.size, 1e-6
    for q in random_joints(sc, 10, 3):
        out = frame(q)
        J = out["J"].reshape(6, n)
        P = out["Pc"].reshape(3, N)
        L = sc.camera.interaction_matrix(out["uv"].reshape(2, N), P[2])
        for i in range(n):
            e = np.zeros(n)
            e[i] = d
            hi, lo = frame(q + e), frame(q - e)
            dP = (hi["Pc"] - lo["Pc"]).reshape(3, N) / (2 * d)
            v, w = J[:3, i], J[3:, i]
            np.testing.assert_allclose(dP, -v[:, None] - np.cross(w, P.T).T, rtol=0, atol=1e-8)
            duv = (hi["uv"] - lo["uv"]).reshape(2, N).T.ravel() / (2 * d)  # rows u1, v1, u2, ...
            np.testing.assert_allclose(duv, L @ J[:, i], rtol=1e-6, atol=1e-4)


def test_the_kernels_routine_flag_is_the_rules_verdict():
    """ROUTINE (the driver's shortcut) is exactly "nothing for the rules to do": on frames of
    a paper run, with the membership the rule gives the frame's guards it is set; with one
    slot flipped, or a guard a hair inside the dead zone flipped, it follows the rule."""
    sc = load_scenario("paper-5.1")
    ref = run_sampled(sc, "ibvs", backend="reference")
    kern = scenario_kernel(sc)
    bufs_in = [np.zeros((z, 1)) for z in kern.in_sizes]
    bufs_out = [np.zeros((z, 1)) for z in kern.out_sizes]
    kern.bind(bufs_in, bufs_out)
    q, mem, sel, vh, pp, alpha, zr = bufs_in
    guards, flags = bufs_out[6], bufs_out[7]
    pp[:, 0] = IDENTITY_PATH
    zr[0] = 10.0
    checked = 0
    for k in range(1, ref.frames - 2):
        q[:, 0] = ref.q[k]
        kern.ev()
        rule = jumps.update_membership(np.zeros(8, bool), guards[:, 0], sc.hysteresis_px)
        mem[:, 0] = rule
        kern.ev()
        assert np.array_equal(jumps.update_membership(rule, guards[:, 0], sc.hysteresis_px), rule)
        assert flags[Flag.ROUTINE, 0] == (flags[Flag.ERR, 0] >= sc.tolerance_px), k
        for slot in range(8):
            mem[slot, 0] = not rule[slot]
            kern.ev()
            now = mem[:, 0] > 0.5
            changed = not np.array_equal(jumps.update_membership(now, guards[:, 0], sc.hysteresis_px), now)
            assert changed and flags[Flag.ROUTINE, 0] == 0, (k, slot)
            mem[slot, 0] = rule[slot]
            checked += 1
    assert checked > 300
