"""Noise and calibration errors of the controller (the plant stays true)."""

import numpy as np
import pytest

import ebvs_hybrid
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.hybrid.automaton import Automaton
from ebvs_hybrid.servo.uncertainty import FrameNoise, Uncertainty


def test_frame_noise_is_held_per_frame_and_seeded():
    n = FrameNoise(1.0, seed=3, frame_period=0.04)
    a, b, c = n(0.0), n(0.039), n(0.04)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.array_equal(FrameNoise(1.0, 3, 0.04)(0.05), c)
    big = np.concatenate([n(k * 0.04).ravel() for k in range(2000)])
    assert big.std() == pytest.approx(1.0, rel=0.05) and abs(big.mean()) < 0.05


def test_noise_reaches_the_controller_not_the_plant(paper52):
    sc = paper52.replace(uncertainty=Uncertainty(pixel_noise_px=2.0, noise_seed=1))
    aut = Automaton(sc, "predict")
    obs = aut.plant.observe(sc.q0, 0.08)
    np.testing.assert_allclose(obs.uv, Automaton(paper52, "predict").plant.observe(sc.q0).uv)
    noise = aut.measure(obs) - obs.uv
    assert 0 < np.abs(noise).max() < 10
    np.testing.assert_allclose(noise, FrameNoise(2.0, 1, sc.frame_period)(0.08), atol=1e-9)


def test_calibration_errors_change_the_controllers_model_only(paper52):
    unc = Uncertainty(focal_error=0.1, depth_error=0.2, emc_rpy_error_deg=(1.0, 0, 0))
    aut = Automaton(paper52.replace(uncertainty=unc), "predict")
    assert aut.camera_model.fx == pytest.approx(1.1 * paper52.camera.fx)
    assert aut.plant.camera is paper52.camera
    assert not np.allclose(aut.plant.eMc_model, paper52.eMc) and np.array_equal(aut.plant.eMc, paper52.eMc)
    assert aut.depth_scale == pytest.approx(1.2)


@pytest.mark.parametrize(
    "field,value",
    [
        ("pixel_noise_px", -1.0),
        ("focal_error", 0.7),
        ("depth_error", float("nan")),
        ("emc_rpy_error_deg", (90.0, 0.0, 0.0)),
        ("noise_seed", -2),
    ],
)
def test_bad_uncertainty_named(field, value):
    with pytest.raises(ModelError, match=f"uncertainty.{field}"):
        Uncertainty(**{field: value})


@pytest.mark.parametrize("engine", ["continuous", "sampled"])
def test_paper_5_2_still_converges_with_moderate_errors(paper52, engine):
    unc = Uncertainty(pixel_noise_px=0.5, focal_error=0.05, depth_error=0.2, emc_translation_error_m=(0.005, 0, 0))
    r = ebvs_hybrid.simulate(paper52.replace(uncertainty=unc), strategy="predict", engine=engine)
    assert r.outcome == "converged"


def test_noisy_runs_repeat_exactly(paper52):
    sc = paper52.replace(uncertainty=Uncertainty(pixel_noise_px=1.0, noise_seed=7))
    a = ebvs_hybrid.simulate(sc, "ibvs", "sampled")
    b = ebvs_hybrid.simulate(sc, "ibvs", "sampled")
    np.testing.assert_array_equal(a.q, b.q)  # seeded: runs repeat exactly


def test_scenario_file_round_trip_with_uncertainty(paper52, tmp_path):
    from ebvs_hybrid.scenario.definition import load_scenario, scenario_to_toml

    sc = paper52.replace(
        uncertainty=Uncertainty(pixel_noise_px=0.3, noise_seed=4, emc_rpy_error_deg=(0.5, 0, 0)),
        smooth_mu=5.0,
        adaptive_gain=(0.3, 0.1, 0.01),
    )
    p = tmp_path / "u.toml"
    p.write_text(scenario_to_toml(sc))
    back = load_scenario(p)
    assert back.uncertainty == sc.uncertainty and back.smooth_mu == 5.0 and back.adaptive_gain == (0.3, 0.1, 0.01)
