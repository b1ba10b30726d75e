"""Certificates: each holds on the nominal run and breaks where it should."""

import dataclasses
import json

import numpy as np
import pytest

import ebvs_hybrid
from ebvs_hybrid.analysis.certificates import certificates
from ebvs_hybrid.cli import main as cli
from ebvs_hybrid.scenario.definition import load_scenario


@pytest.fixture(scope="module")
def sc():
    return load_scenario("paper-5.1")


def _cert(sc, engine="sampled", strategy="hold"):
    r = ebvs_hybrid.simulate(sc, strategy=strategy, engine=engine)
    return r, certificates(r, sc)


def test_visibility_certified_on_the_nominal_run_and_the_step_is_the_frames(sc):
    r, c = _cert(sc)
    steps = np.max(np.abs(np.diff(r.features, axis=0)), axis=(1, 2))
    assert c["max_pixel_step_px"] == steps.max() and c["max_pixel_step_at_s"] == r.t[np.argmax(steps)]
    assert c["band_px"] == 60.0 and c["visibility_certified"]
    # the a-priori first-order bound is within a few px of what the frames show
    assert abs(c["pixel_step_bound_px"] - c["max_pixel_step_px"]) < 5


@pytest.mark.parametrize("engine", ["sampled", "continuous"])
def test_a_narrow_band_and_a_high_gain_break_visibility(sc, engine):
    _, c = _cert(sc.replace(band_px=3.0, lam=0.6), engine)
    assert not c["visibility_certified"]
    assert c["max_pixel_step_px"] > 3.0 and c["pixel_step_bound_px"] > 3.0


@pytest.mark.parametrize("engine", ["sampled", "continuous"])
def test_hysteresis_gives_a_dwell_bound_that_the_run_respects(sc, engine):
    r, c = _cert(sc.replace(hysteresis_px=5.0), engine)
    bound, seen = c["inter_event_time_bound_s"], c["min_same_guard_interval_s"]
    assert bound == pytest.approx(5.0 / c["max_guard_rate_px_per_s"]) and bound > 0
    assert seen is not None and seen >= bound and c["inter_event_certified"]
    # without hysteresis there is no bound: a grazing touch gives crossings 0 s apart
    _, c0 = _cert(sc, engine)
    assert c0["inter_event_time_bound_s"] is None and not c0["inter_event_certified"]


def test_lyapunov_decreases_in_on_with_a_true_model(sc):
    for engine in ("sampled", "continuous"):
        _, c = _cert(sc, engine)
        assert c["lyapunov_on_decreasing"] and abs(c["lyapunov_min_eig"]) < 1e-9
        assert c["lyapunov_max_on_rate_px2_per_s"] < 0
        assert c["lyapunov_off_spans"] == 3 and c["lyapunov_off_growth_px2"] > 0  # hold drifts while blind


def test_a_hand_eye_error_breaks_the_lyapunov_certificate(sc):
    bad = sc.replace(uncertainty=dataclasses.replace(sc.uncertainty, emc_rpy_error_deg=(30.0, 0.0, 0.0)))
    _, c = _cert(bad)
    assert not c["lyapunov_on_decreasing"] and c["lyapunov_min_eig"] < -1 and c["lyapunov_max_on_rate_px2_per_s"] > 0


def test_a_depth_error_makes_the_eigenvalue_negative_while_v_still_decreases(sc):
    """λ_min(sym(L E L̂⁺)) < 0 is no proof of increase: the bound is sufficient only."""
    bad = sc.replace(uncertainty=dataclasses.replace(sc.uncertainty, depth_error=-0.8))
    _, c = _cert(bad)
    assert c["lyapunov_min_eig"] < -1 and c["lyapunov_on_decreasing"]


def test_cli_simulate_certificates(capsys):
    assert (
        cli.main(["simulate", "paper-5.1", "--engine", "sampled", "--json", "--certificates", "--hysteresis", "5"]) == 0
    )
    out = json.loads(capsys.readouterr().out)
    c = out["certificates"]
    assert c["visibility_certified"] and c["inter_event_certified"] and c["lyapunov_on_decreasing"]
    assert cli.main(["simulate", "paper-5.1", "--engine", "sampled", "--json"]) == 0
    assert "certificates" not in json.loads(capsys.readouterr().out)
