"""The linearised ON loop (python-control) against finite differences and simulations."""

import json

import numpy as np
import pytest

from ebvs_hybrid import load_scenario
from ebvs_hybrid.analysis.linear import closed_loop, linear_analysis, measured_rate
from ebvs_hybrid.cli.main import main
from ebvs_hybrid.engines.api import simulate
from ebvs_hybrid.servo.plant import Plant


@pytest.mark.parametrize("name", ["paper-5.1", "paper-5.2"])
@pytest.mark.parametrize("engine", ["continuous", "sampled"])
def test_predicted_and_simulated_rates_agree_within_10_percent(name, engine):
    a = linear_analysis(load_scenario(name), engine=engine)
    assert a["relative_difference"] < 0.10
    sc = load_scenario(name)
    expected = sc.gain if engine == "continuous" else -np.log(1 - sc.lam) / sc.frame_period
    assert a["predicted_rate"] == pytest.approx(expected, rel=1e-9)


def test_output_matrix_is_the_interaction_matrix_by_finite_differences(paper52):
    # C maps the camera pose error to the feature error: check against moving the robot.
    sys = closed_loop(paper52)
    plant = Plant.from_scenario(paper52)
    J = paper52.robot.jacobc(paper52.q_star, paper52.eMc)
    rng = np.random.default_rng(0)
    for _ in range(3):
        v = rng.normal(size=6) * np.array([0.01, 0.01, 0.01, 0.02, 0.02, 0.02])
        dq = np.linalg.pinv(J) @ v
        eps = 1e-6
        e_plus = plant.observe(paper52.q_star + eps * dq).uv - paper52.s_star
        e_minus = plant.observe(paper52.q_star - eps * dq).uv - paper52.s_star
        de = (e_plus - e_minus).T.reshape(-1) / (2 * eps)
        np.testing.assert_allclose(sys.C @ v, de, rtol=1e-5, atol=1e-6)


def test_discrete_poles_are_one_minus_lambda(paper51):
    import control

    p = control.poles(closed_loop(paper51, "sampled"))
    np.testing.assert_allclose(np.abs(p), 1 - paper51.lam, atol=1e-9)


def test_measured_rate_of_a_synthetic_exponential(paper51):
    r = simulate(paper51, strategy="ibvs", engine="continuous")
    r.features = r.s_star + (r.features[:1] - r.s_star) * 0 + 10 * np.exp(-3.0 * r.t)[:, None, None]
    assert measured_rate(r) == pytest.approx(3.0, rel=1e-6)


def test_cli_linear_json(capsys):
    assert main(["linear", "paper-5.2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"predicted_rate", "simulated_rate"} <= set(out)
    assert abs(out["predicted_rate"] - out["simulated_rate"]) / out["predicted_rate"] < 0.1
