"""The continuous engine's compiled kernel (:mod:`ebvs_hybrid.engines.codegen.flow_kernel`,
compiled and bound by :mod:`ebvs_hybrid.engines.codegen.flow_library`).

On random joint vectors around paper-5.1's start, in each mode, the ``point`` function's
outputs against the automaton's numpy functions they stand for (``Plant.observe``,
``DHRobot.jacobc``, ``Automaton.twist`` with the held command and the prediction,
``Plant.joint_rates``, the guards, the convergence and fault margins, the scan's
``A = L(s, Z) cJ``); its camera Jacobian against finite differences of its own camera-frame
points (no Jacobian code in the oracle); the ``dense`` function's margins on a dense
output against the guards of the state it reaches. (The fused RK45 ``step`` is held to
scipy's RK45 in tests/test_rk45.py.)
"""

from __future__ import annotations

import numpy as np
import pytest

from ebvs_hybrid import load_scenario
from ebvs_hybrid.engines.codegen.flow_kernel import MODE_LAYOUT, ContinuousSpec
from ebvs_hybrid.engines.codegen.flow_library import continuous_kernel
from ebvs_hybrid.engines.continuous.compiled_model import CompiledModel
from ebvs_hybrid.hybrid.automaton import Automaton, Mode


@pytest.fixture(scope="module")
def paper():
    sc = load_scenario("paper-5.1")
    return sc, Automaton(sc, "predict"), Automaton(sc, "hold"), Automaton(sc.replace(hold_frame="camera"), "hold")


def state_in(aut, mode):
    """The automaton's discrete state in ``mode``, entered at t = 0 from the start's image."""
    sc = aut.scenario
    obs = aut.plant.observe(sc.q0)
    d = aut.initial_state(obs)
    d = aut.record_image(d, obs, aut.twist(d, 0.0, obs))
    return aut.enter(d, mode, 0.0, obs)


def kernel_in(aut, d):
    """The kernel with its mode vector written for ``d`` (as the compiled model writes it)."""
    model = CompiledModel(aut)
    model.set_state(d)
    return model.kern


def point(kern, t, q):
    kern.t[0], kern.q[:] = t, q
    kern.point()
    return {k: v.copy() for k, v in kern.p.items()}


def random_joints(sc, n, seed, spread=0.15):
    rng = np.random.default_rng(seed)
    return sc.q0[None, :] + rng.normal(0.0, spread, (n, sc.q0.size))


@pytest.mark.parametrize(
    "mode, hold_frame",
    [(Mode.ON, "base"), (Mode.OFF_HOLD, "base"), (Mode.OFF_HOLD, "camera"), (Mode.OFF_PREDICT, "base")],
    ids=["ON", "OFF_HOLD-base", "OFF_HOLD-camera", "OFF_PREDICT"],
)
def test_the_point_outputs_are_the_automatons(paper, mode, hold_frame):
    sc, predict, hold_base, hold_camera = paper
    aut = (hold_camera if hold_frame == "camera" else hold_base) if mode is Mode.OFF_HOLD else predict
    d = state_in(aut, mode)
    assert d.mode is mode and (mode is not Mode.OFF_HOLD or (d.v_hold is None) == (hold_frame == "camera"))
    kern = kernel_in(aut, d)
    certified = 0
    for i, q in enumerate(random_joints(sc, 20, 4)):
        t = 0.05 * i
        p = point(kern, t, q)
        obs = aut.plant.observe(q, t)
        J = sc.robot.jacobc(q, sc.eMc)
        np.testing.assert_allclose(p["Pc"], obs.P_c.ravel(), rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(p["uv"], obs.uv.ravel(), rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(p["J"], J.ravel(), rtol=0, atol=1e-12)
        np.testing.assert_allclose(p["guards"], aut.regions.guards(obs.uv).ravel(), rtol=0, atol=1e-9)
        A = sc.camera.interaction_matrix(obs.uv, obs.Z) @ J
        np.testing.assert_allclose(p["A"], A.ravel(), rtol=1e-9, atol=1e-7)
        v, s = aut.command(d, t, obs)
        np.testing.assert_allclose(p["v"], v, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(p["s_ctrl"], np.asarray(s).ravel(), rtol=1e-12, atol=1e-9, equal_nan=True)
        ex, ref = p["extras"], aut.fault_margins(q, obs, J)
        assert ex[0] == pytest.approx(aut.convergence_margin(obs), abs=1e-9)
        for row in (0, 1, 2, 4):  # depth, border, joint limits, retreat (FAULTS order)
            assert ex[1 + row] == pytest.approx(ref[row], rel=1e-12, abs=1e-9)
        cert_j, cert_l, fin = p["flags"]
        assert fin == 1
        if cert_j and cert_l:
            certified += 1
            assert ex[4] == 1.0 and ref[3] > 0  # the certified stand-in of the singularity margin
            np.testing.assert_allclose(p["qd"], aut.plant.joint_rates(q, v), rtol=1e-9, atol=1e-12)
            assert p["ratio"][0] == pytest.approx(aut.plant.rate_ratio(q, v), rel=1e-9)
    assert certified >= 15


def test_the_camera_jacobian_is_the_points_velocity(paper):
    """Column i of ``J`` is the camera twist of joint i's unit rate: the camera-frame points
    move at ``Ṗ = -v - ω × P``, against central differences of the kernel's own ``Pc``."""
    sc, aut = paper[:2]
    kern = kernel_in(aut, state_in(aut, Mode.ON))
    N, n, h = sc.s_star.shape[1], sc.q0.size, 1e-6
    for q in random_joints(sc, 8, 5):
        p = point(kern, 0.0, q)
        J, P = p["J"].reshape(6, n), p["Pc"].reshape(3, N)
        for i in range(n):
            e = np.zeros(n)
            e[i] = h
            dP = (point(kern, 0.0, q + e)["Pc"] - point(kern, 0.0, q - e)["Pc"]).reshape(3, N) / (2 * h)
            np.testing.assert_allclose(dP, -J[:3, i, None] - np.cross(J[3:, i], P.T).T, rtol=0, atol=1e-8)


def test_the_dense_margins_are_the_guards_where_the_dense_output_is(paper):
    """``dense(x, h, h/2, y_a, Q, side)``: at ``y(x) = y_a + h Σ_j Q_j x^(j+1)`` the watched
    margins ``side · g + h/2``, ``‖s - s*‖∞ - tol``, the border margin and the pixels."""
    sc, aut = paper[:2]
    kern = continuous_kernel(ContinuousSpec.from_automaton(aut))
    rng = np.random.default_rng(6)
    N, n, hh = sc.s_star.shape[1], sc.q0.size, 0.75
    for q in random_joints(sc, 10, 6, spread=0.05):
        x, h = float(rng.uniform()), float(rng.uniform(0.001, 0.05))
        Q = rng.normal(0.0, 0.5, (n, 4))
        side = np.where(rng.random(2 * N) < 0.5, 1.0, -1.0)
        kern.din[:] = np.concatenate([[x, h, hh], q, Q.ravel(), side])
        kern.dense()
        y = q + h * Q @ x ** np.arange(1, 5)
        obs = aut.plant.observe(y)
        g = aut.regions.guards(obs.uv).ravel()
        out = kern.dout
        np.testing.assert_allclose(out[: 2 * N], side * g + hh, rtol=0, atol=1e-9)
        assert out[2 * N] == pytest.approx(-aut.convergence_margin(obs), abs=1e-9)
        assert out[2 * N + 1] == pytest.approx(float(np.min(sc.camera.border_margin(obs.uv))), abs=1e-9)
        np.testing.assert_allclose(out[2 * N + 2 :], obs.uv.T.ravel(), rtol=1e-12, atol=1e-9)


def test_the_mode_layout_covers_the_mode_vector():
    """Every slot of the mode vector has one meaning (the layout's entries do not overlap)."""
    from ebvs_hybrid.engines.codegen.flow_kernel import MODE_SIZE

    used = np.zeros(MODE_SIZE, int)
    for v in MODE_LAYOUT.values():
        used[v] += 1
    assert np.all(used == 1)


@pytest.mark.compiled_c
def test_the_kernel_without_a_compiler_is_the_same(paper51, monkeypatch):
    """EBVS_JIT=0 (or no C compiler): the traced functions on CasADi's virtual machine give
    the compiled library's numbers at random states, in every mode."""
    from ebvs_hybrid.engines.codegen.flow_kernel import MODE_LAYOUT as L
    from ebvs_hybrid.engines.codegen.flow_kernel import ContinuousSpec
    from ebvs_hybrid.engines.codegen.flow_library import ContinuousKernel, continuous_kernel

    spec = ContinuousSpec.from_automaton(Automaton(paper51, "predict"))
    fast = continuous_kernel(spec)
    assert fast.point_fn.class_name() == "External"  # the compiled library
    monkeypatch.setenv("EBVS_JIT", "0")
    slow = ContinuousKernel(spec)
    assert slow.point_fn.class_name() == "SXFunction"  # the traced function on the VM
    rng = np.random.default_rng(5)
    for trial in range(30):
        for k in (fast, slow):
            k.m[:] = 0.0
            k.m[L["beta"]], k.m[L["zr"]], k.m[L["t0"]] = 0.4, 2.0, 0.1
            k.m[L["hold"]], k.m[L["hold_base"]], k.m[L["pred"]] = trial % 3 == 1, trial % 2, trial % 3 == 2
            k.m[L["vh"]] = np.linspace(-0.1, 0.1, 6)
            k.m[L["pp"]] = np.concatenate(
                [
                    np.eye(3).ravel(),
                    [0, 0, 1, 0.3],
                    [0.01, 0.02, 0.5],
                    [0.0, 0.0, -0.02],
                    [0.1, 0.0, -0.5],
                    [0, 0, 0.02],
                ]
            )
        q = paper51.q0 + rng.normal(0, 0.05, 7)
        for k in (fast, slow):
            k.t[0], k.q[:] = 0.3, q
            k.point()
            k.s_in["t"][0], k.s_in["h"][0] = 0.3, 0.01
            k.s_in["prev"][:] = (
                np.resize(np.r_[q, rng.normal(0, 0.1, 7)], k.s_in["prev"].size) if k is fast else fast.s_in["prev"]
            )
            k.s_in["par"][:] = (1e-8, 1e-10, 1e-6, 1.0, 0.0)
            k.s_in["shift"][:], k.s_in["dir"][:] = 0.0, np.where(np.arange(14) % 3, 1.0, -1.0)
            k.step()
            k.din[:] = np.r_[0.4, 0.01, 0.0, q, rng.normal(0, 0.1, 28) if k is fast else fast.din[10:38], np.ones(8)]
            k.dense()
        for name in fast.p:
            np.testing.assert_allclose(fast.p[name], slow.p[name], rtol=1e-13, atol=1e-12, equal_nan=True)
        for name in fast.s_out:
            np.testing.assert_allclose(fast.s_out[name], slow.s_out[name], rtol=1e-12, atol=1e-11, equal_nan=True)
        np.testing.assert_allclose(fast.dout, slow.dout, rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize("mode", [Mode.ON, Mode.OFF_HOLD], ids=["ON", "OFF_HOLD"])
def test_the_servo_flow_is_the_reference_models(mode):
    """With the joint-velocity servo (a 20 ms lag and the acceleration limit) the state is
    ``y = [q; w]`` and the kernel's flow ``[w; ẇ]`` that of
    :class:`~ebvs_hybrid.engines.continuous.models.ReferenceModel`, on random states whose
    rates ``w`` are far enough from the command that the clip binds on some joints and not on
    others; the scan's outputs read ``q``'s rows (the same pixels as at ``q`` alone)."""
    from ebvs_hybrid.engines.continuous.models import ReferenceModel

    sc = load_scenario("paper-5.1").replace(lag_s=0.02, acceleration=True)
    aut = Automaton(sc, "hold")
    d = state_in(aut, mode)
    model, ref = CompiledModel(aut), ReferenceModel(aut)
    assert model.kern.spec.servo == (0.02, tuple(sc.robot.qdd_max.tolist())) and model.kern.spec.ny == 14
    model.set_state(d)
    ref.set_state(d)
    rng = np.random.default_rng(7)
    clipped = free = 0
    for i, q in enumerate(random_joints(sc, 12, 5)):
        y = np.concatenate([q, rng.normal(0.0, 0.3, q.size)])
        t = 0.05 * i
        f, g = model.flow(t, y), ref.flow(t, y)
        np.testing.assert_allclose(f, g, rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(f[:7], y[7:])  # q̇ = w
        hit = np.isclose(np.abs(g[7:]), sc.robot.qdd_max, rtol=0, atol=1e-12)
        clipped, free = clipped + int(hit.sum()), free + int((~hit).sum())
        np.testing.assert_allclose(model.observe(t, y).uv, ref.observe(t, y).uv, rtol=1e-12, atol=1e-9)
    assert clipped > 0 and free > 0


def test_the_traced_functions_kept_in_the_cache_are_the_trace(paper, tmp_path, monkeypatch):
    """flow_library.traced: the first call traces and keeps the functions, the next loads them
    without tracing; the loaded functions are the trace's instructions (the same bits at
    random inputs); a damaged file is traced again and rewritten."""
    from helpers import same_bits

    from ebvs_hybrid.engines.codegen import flow_library

    spec = ContinuousSpec.from_automaton(paper[1])
    first = flow_library.traced(spec, str(tmp_path))
    kept = list(tmp_path.glob("*.sx.z"))
    assert len(kept) == 1
    real_trace = flow_library.trace

    def no_trace(spec):
        raise AssertionError("traced again")

    monkeypatch.setattr(flow_library, "trace", no_trace)
    loaded = flow_library.traced(spec, str(tmp_path))
    assert [f.class_name() for f in loaded] == ["SXFunction"] * 3
    rng = np.random.default_rng(8)
    for f, g in zip(loaded, real_trace(spec)):
        assert f.name() == g.name() and f.n_instructions() == g.n_instructions()
        for _ in range(3):
            args = [rng.normal(0.0, 1.0, f.size_in(i)) for i in range(f.n_in())]
            for a, b in zip(f.call(args), g.call(args)):
                assert same_bits(np.array(a).ravel(), np.array(b).ravel())
    kept[0].write_bytes(kept[0].read_bytes()[:1000])  # damaged: traced again and rewritten
    monkeypatch.setattr(flow_library, "trace", real_trace)
    again = flow_library.traced(spec, str(tmp_path))
    assert [f.n_instructions() for f in again] == [f.n_instructions() for f in first]
    monkeypatch.setattr(flow_library, "trace", no_trace)
    assert [f.n_instructions() for f in flow_library.traced(spec, str(tmp_path))] == [f.n_instructions() for f in first]
