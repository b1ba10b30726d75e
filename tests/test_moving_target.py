"""The moving-target plate (pymunk): rest before the push, Coulomb friction, the wall bounce,
a continuous wMo(t), one-line errors, and the moving-target scenario's documented outcomes."""

import json

import numpy as np
import pytest

import ebvs_hybrid
from ebvs_hybrid.cli.main import main
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.model.moving_target import build_motion, parse_spec, simulate_plate
from ebvs_hybrid.scenario.definition import Scenario, load_scenario, scenario_to_toml

G = 9.81
WMO0 = sm.transl(0.5, -0.1, 0.2) @ sm.rpy2tr(0.3, -0.2, 1.0)


def slide(v, mu=0.3, t_push=0.5, t_max=5.0, **extra):
    return build_motion({"push_time_s": t_push, "push_velocity_mps": list(v), "friction": mu, **extra}, WMO0, t_max)


def test_at_rest_before_the_push():
    m = slide([0.3, 0.1])
    for t in (0.0, 0.1, 0.49, 0.5):
        assert np.array_equal(m.wMo(t), WMO0)
        assert m.planar(t) == (0.0, 0.0, 0.0)
    assert m.trajectory.t[0] == 0.5 and np.all(m.trajectory.pose[0] == 0)
    assert not np.allclose(m.wMo(0.6), WMO0)


@pytest.mark.parametrize("v0,mu", [(0.3, 0.3), (0.5, 0.2), (0.2, 0.6)])
def test_friction_stopping_distance_and_time(v0, mu):
    ang = 0.7  # an oblique push: the plate slides along a straight line and stops
    m = slide([v0 * np.cos(ang), v0 * np.sin(ang)], mu=mu)
    x, y, th = m.planar(10.0)
    d = v0**2 / (2 * mu * G)
    # Semi-implicit Euler at step dt overshoots the analytic v²/(2μg) by about v0·dt/2.
    assert np.hypot(x, y) == pytest.approx(d + v0 * 1e-3 / 2, abs=v0 * 1e-3 / 4)
    assert np.arctan2(y, x) == pytest.approx(ang, abs=1e-9) and th == pytest.approx(0, abs=1e-12)
    assert m.t_stop - m.t_push == pytest.approx(v0 / (mu * G), abs=2e-3)
    # Constant deceleration μg, then at rest for good.
    speed = np.hypot(*m.trajectory.velocity[:, :2].T)
    dv = -np.diff(speed)
    assert np.all(dv[:-1] == pytest.approx(mu * G * 1e-3, rel=1e-6)) and 0 < dv[-1] <= mu * G * 1e-3 + 1e-12
    assert speed[-1] == 0 and m.planar(m.t_stop) == m.planar(m.t_stop + 3)


def test_spin_decelerates_and_stops():
    m = build_motion(
        {"push_time_s": 0.0, "push_velocity_mps": [0.0, 0.0], "push_angular_velocity_dps": 90.0, "friction": 0.3},
        WMO0,
        5.0,
    )
    w = m.trajectory.velocity[:, 2]
    assert w[0] == pytest.approx(np.pi / 2) and np.all(np.diff(w) <= 0) and w[-1] == 0
    # A uniform square of side a: torque μ m g r̄ with r̄ = a(√2 + ln(1 + √2))/6, k² = a²/6.
    a = 0.2
    alpha = 0.3 * G * a * (np.sqrt(2) + np.log1p(np.sqrt(2))) / 6 / (a * a / 6)
    assert m.t_stop == pytest.approx((np.pi / 2) / alpha, abs=2e-3)
    x, y, th = m.planar(5.0)
    assert (
        abs(x) < 1e-9
        and abs(y) < 1e-9
        and th == pytest.approx((np.pi / 2) ** 2 / (2 * alpha) + np.pi / 2 * 1e-3 / 2, rel=1e-3)
    )


@pytest.mark.parametrize("e", [0.3, 0.8])
def test_bounces_off_the_wall(e):
    # A wall along the y axis, 4 cm beyond the plate's right edge (half side 0.1 m).
    wall = {"point_m": [0.14, 0.0], "angle_deg": 90.0, "restitution": e}
    m = slide([0.6, 0.05], wall=wall)
    (tb,) = m.bounces()
    tr = m.trajectory
    k = int(np.searchsorted(tr.t, tb))
    v_in, v_out = tr.velocity[k - 1], tr.velocity[k]
    assert v_in[0] > 0.3 and v_out[0] == pytest.approx(-e * v_in[0], rel=1e-3)  # normal: reversed, scaled by e
    assert v_out[1] == pytest.approx(v_in[1], rel=0.05)  # tangential: kept (frictionless wall)
    assert abs(v_out[2]) < 1e-9  # a face-on hit does not spin the plate
    # It touched the wall (the plate's edge reached the wall's face) and never went through it.
    assert tr.pose[:, 0].max() == pytest.approx(0.04 - 0.005, abs=1e-3)
    # Without the wall the same push slides further.
    assert slide([0.6, 0.05]).planar(9)[0] > m.planar(9)[0] + 0.02


def test_wMo_is_continuous_and_rigid():
    wall = {"point_m": [0.0, 0.16], "angle_deg": 3.0, "restitution": 0.5}
    m = build_motion(
        {"push_time_s": 0.2, "push_velocity_mps": [0.1, 0.9], "push_angular_velocity_dps": 40.0, "wall": wall},
        WMO0,
        3.0,
    )
    assert m.bounces()
    ts = np.arange(0.0, 1.0, 1e-4)
    P = np.array([m.wMo(t) for t in ts])
    R = P[:, :3, :3]
    assert np.allclose(R @ R.transpose(0, 2, 1), np.eye(3), atol=1e-12) and np.allclose(np.linalg.det(R), 1)
    # Lipschitz in t: no jump larger than the top speed (translation) or spin (rotation) allows.
    v_max = np.hypot(*m.trajectory.velocity[:, :2].T).max()
    w_max = np.abs(m.trajectory.velocity[:, 2]).max()
    assert np.abs(np.diff(P[:, :3, 3], axis=0)).max() <= v_max * 1e-4 * (1 + 1e-6)
    assert np.abs(np.diff(R, axis=0)).max() <= w_max * 1e-4 * (1 + 1e-6)
    # The plate moves in the target's plane: the o-frame z axis and the plane's height are fixed.
    assert np.allclose(R[:, :, 2], WMO0[:3, 2]) and np.allclose((P[:, :3, 3] - WMO0[:3, 3]) @ WMO0[:3, 2], 0)


def test_deterministic():
    ms = parse_spec(
        {
            "push_time_s": 0.1,
            "push_velocity_mps": [0.4, 0.3],
            "push_angular_velocity_dps": 30.0,
            "wall": {"point_m": [0.0, 0.15], "angle_deg": 10.0, "restitution": 0.6},
        },
        4.0,
    )
    a, b = simulate_plate.__wrapped__(ms, 4.0), simulate_plate.__wrapped__(ms, 4.0)
    assert np.array_equal(a.pose, b.pose) and np.array_equal(a.velocity, b.velocity) and a.t_stop == b.t_stop


GOOD = {"push_time_s": 0.2, "push_velocity_mps": [0.0, 0.8]}


@pytest.mark.parametrize(
    "change,field",
    [
        ({"push_velocity_mps": [0.1]}, "target.motion.push_velocity_mps"),
        ({"push_velocity_mps": "fast"}, "target.motion.push_velocity_mps"),
        ({"push_velocity_mps": [0.0, 1e9]}, "target.motion.push_velocity_mps"),
        ({"push_time_s": 30.0}, "target.motion.push_time_s"),
        ({"push_time_s": -1}, "target.motion.push_time_s"),
        ({"friction": -0.1}, "target.motion.friction"),
        ({"friction": float("nan")}, "target.motion.friction"),
        ({"step_s": 0.5}, "target.motion.step_s"),
        ({"plate_size_m": [0.2, 0.0]}, "target.motion.plate_size_m"),
        ({"spin": 3}, "target.motion.spin"),
        ({"wall": 3}, "target.motion.wall"),
        ({"wall": {"point_m": [0.0, 0.2], "restitution": 1.5}}, "target.motion.wall.restitution"),
        ({"wall": {"point_m": [0.0, 0.05]}}, "target.motion.wall.point_m"),  # through the plate
        ({"wall": {"angle_deg": 0.0}}, "target.motion.wall.point_m"),  # missing
    ],
)
def test_bad_spec_is_a_one_line_model_error(change, field):
    with pytest.raises(ModelError) as exc:
        build_motion({**GOOD, **change}, WMO0, 10.0)
    msg = str(exc.value)
    assert exc.value.field == field and msg.startswith(field + ":") and "\n" not in msg


def test_bad_spec_through_the_scenario_file(tmp_path):
    text = scenario_to_toml(load_scenario("moving-target")).replace("restitution = 0.3", "restitution = -2")
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ModelError, match=r"^target\.motion\.wall\.restitution: got -2"):
        load_scenario(p)
    d = load_scenario("moving-target").to_dict()
    d["target"]["motion"] = [1, 2]
    with pytest.raises(ModelError, match=r"^target\.motion:"):
        Scenario.from_dict(d)


def test_scenario_round_trip_and_push_during_off_predict():
    sc = load_scenario("moving-target")
    m = sc.target_motion
    s = m.summary()
    assert s["bounces"] == 1 and 0.04 < s["displacement_m"] < 0.06 and s["stop_time_s"] < 0.4
    assert scenario_to_toml(sc) and Scenario.from_dict(sc.to_dict()).target_motion.summary() == s
    # Same arm, camera and target as paper-5.2; predict there is in OFF_PREDICT at the push.
    p52 = load_scenario("paper-5.2")
    assert np.array_equal(sc.wMo, p52.wMo) and np.array_equal(sc.q0, p52.q0)
    r = ebvs_hybrid.simulate(p52, strategy="predict", engine="sampled")
    k = int(np.searchsorted(r.t, m.t_push))
    assert r.mode[k] == "OFF_PREDICT"


# The documented outcomes (models/scenarios/moving-target.toml, docs/results.md "A moving target: what happens").
OUTCOMES = {"ibvs": "converged", "hold": "converged", "predict": "local_minimum", "odometry": "local_minimum"}


@pytest.mark.parametrize("engine", ["sampled", "continuous"])
def test_cli_outcomes_are_the_documented_ones(capsys, engine):
    for strategy, outcome in OUTCOMES.items():
        assert main(["simulate", "moving-target", "--strategy", strategy, "--engine", engine, "--json"]) == 0
        m = json.loads(capsys.readouterr().out)
        assert (m["scenario"], m["outcome"]) == ("moving-target", outcome), strategy
        if outcome == "local_minimum":
            # Stuck in OFF after the first event: the features rest outside every ON region.
            assert m["n_events"] == 1 and m["off_intervals"] == 1 and m["final_error_px"] > 45


def test_prediction_error_is_the_target_displacement():
    sc = load_scenario("moving-target")
    shift_px = sc.camera.fx * sc.target_motion.summary()["displacement_m"] / sc.Z_star  # ≈ 55 px
    for strategy in ("predict", "odometry"):
        r = ebvs_hybrid.simulate(sc, strategy=strategy, engine="sampled")
        err = r.diagnostics["prediction_error_px"]
        static = ebvs_hybrid.simulate("paper-5.2", strategy=strategy, engine="sampled").diagnostics[
            "prediction_error_px"
        ]
        # On the static paper-5.2 odometry is exact and the straight-line prediction is off
        # by ~14 px (the real IBVS path is not a straight line); the push adds the shift.
        assert static < (1e-6 if strategy == "odometry" else 20)
        assert 0.9 * shift_px < err < static + 1.2 * shift_px
