"""Scenario loading, validation, export round trip, and the exactly reachable target."""

import tomllib

import numpy as np
import pytest

import ebvs_hybrid
from ebvs_hybrid.errors import EbvsError, ModelError
from ebvs_hybrid.scenario.definition import Scenario, load_scenario, scenario_names, scenario_to_toml
from ebvs_hybrid.servo.plant import Plant


def test_builtins_listed():
    assert {"paper-5.1", "paper-5.2"} <= set(scenario_names())


@pytest.mark.parametrize("name", ["paper-5.1", "paper-5.2"])
def test_s_star_is_exactly_reachable(name):
    sc = load_scenario(name)
    obs = Plant.from_scenario(sc).observe(sc.q_star)
    np.testing.assert_allclose(obs.uv, sc.s_star, atol=1e-9)
    np.testing.assert_allclose(obs.Z, sc.Z_star, atol=1e-12)
    # About a 0.1 m quadrilateral at 0.5 m (docs/design.md, *The plant*).
    side = np.linalg.norm(sc.P_o[:, 1] - sc.P_o[:, 0])
    assert 0.08 < side < 0.16


@pytest.mark.parametrize("name", ["paper-5.1", "paper-5.2"])
def test_seed_values(name):
    sc = load_scenario(name)
    seed = {
        "paper-5.1": [249, 156, 382, 156, 388, 305, 247, 304],
        "paper-5.2": [249, 162, 381, 156, 389, 303, 247, 310],
    }
    assert sc.s_star.T.reshape(-1).tolist() == seed[name]
    assert sc.lam == 0.1 and sc.band_px == 60 and sc.square_px == 60
    # The paper's start: exactly one feature in the outer band, none in a square.
    m = sc.regions.membership(Plant.from_scenario(sc).observe(sc.q0).uv)
    assert m[:, 0].sum() == 1 and not m[:, 1].any()


@pytest.mark.parametrize("name", ["paper-5.1", "paper-5.2"])
def test_export_round_trip(name, tmp_path):
    sc = load_scenario(name)
    text = scenario_to_toml(sc)
    p = tmp_path / "s.toml"
    p.write_text(text)
    sc2 = load_scenario(p)
    assert sc2.to_dict() == sc.to_dict()
    np.testing.assert_allclose(sc2.q0, sc.q0, atol=1e-12)
    np.testing.assert_allclose(sc2.wMo, sc.wMo, atol=1e-12)
    assert tomllib.loads(text)["robot"]["d_m"] == [0.317, 0.0, 0.45, 0.0, 0.48, 0.0, 0.07]


def _base():
    return load_scenario("paper-5.1").to_dict()


@pytest.mark.parametrize(
    "path,value,field",
    [
        (("control", "lambda"), -0.1, "control.lambda"),
        (("control", "frame_period_s"), 0.0, "control.frame_period_s"),
        (("control", "interaction"), "sideways", "control.interaction"),
        (("regions", "band_px"), 400.0, "regions.band_px"),
        (("regions", "square_px"), 200.0, "regions.square_px"),
        (("target", "desired_features_px"), [1, 2, 3], "target.desired_features_px"),
        (("target", "desired_depth_m"), float("nan"), "target.desired_depth_m"),
        (("initial", "q_deg"), [0, 0, 0, 0, 0, 0, 500], "initial.q_deg"),
        (("initial", "q_deg"), [0, 20, 0, 100, 0, 60, "x"], "initial.q_deg"),
        (("termination", "t_max_s"), -1, "termination.t_max_s"),
        (("control", "lambada"), 0.1, "control.lambada"),
        (("control", "hold_frame"), "world", "control.hold_frame"),
        (("prediction", "path"), "curved", "prediction.path"),
    ],
)
def test_bad_field_is_named(path, value, field):
    d = _base()
    d.setdefault(path[0], {})[path[1]] = value
    with pytest.raises(ModelError) as exc:
        Scenario.from_dict(d)
    msg = str(exc.value)
    assert msg.startswith(field) and "\n" not in msg
    assert isinstance(exc.value, ValueError)


def test_target_behind_camera_at_start_rejected():
    d = _base()
    d["initial"]["q_deg"] = [170, 20, 0, 100, 0, 60, 0]
    with pytest.raises(ModelError, match="initial.q_deg"):
        Scenario.from_dict(d)


def test_unknown_name_and_bad_file(tmp_path):
    with pytest.raises(EbvsError, match="scenario"):
        load_scenario("paper-9")
    p = tmp_path / "x.toml"
    p.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(EbvsError, match="scenario"):
        load_scenario(p)


def test_simulate_rejects_unknown_strategy_and_engine():
    with pytest.raises(ModelError, match="strategy"):
        ebvs_hybrid.simulate("paper-5.1", strategy="teleport")
    with pytest.raises(ModelError, match="engine"):
        ebvs_hybrid.simulate("paper-5.1", engine="quantum")


def test_hold_frame_and_prediction_path_round_trip_and_replace(paper51):
    assert paper51.hold_frame.value == "base" and paper51.prediction_path.value == "seed"
    sc = paper51.replace(hold_frame="camera", prediction_path="camera-line")
    back = Scenario.from_dict(tomllib.loads(scenario_to_toml(sc)))
    assert back.hold_frame.value == "camera" and back.prediction_path.value == "camera-line"
    with pytest.raises(ModelError, match="^control.hold_frame"):
        paper51.replace(hold_frame="sideways")


def test_first_lock_is_the_dwell_in_seconds(paper51):
    assert paper51.first_lock == 0.04
    fast = paper51.with_frame_period(0.01)
    assert fast.first_lock == 0.04 and fast.dwell == 0.04  # the hybrid model does not change with T
    assert paper51.replace(min_dwell=0.0).first_lock == paper51.frame_period


def test_field_table_in_the_docs_is_the_declared_one():
    from pathlib import Path

    from ebvs_hybrid.scenario.fields import field_table

    assert field_table() in (Path(__file__).parents[1] / "docs" / "scenario.md").read_text()


def test_dataclass_defaults_are_the_declared_ones():
    import dataclasses

    from ebvs_hybrid.scenario.fields import FIELDS

    defaults = {f.name: f.default for f in dataclasses.fields(Scenario)}
    for spec in FIELDS:
        assert defaults[spec.attr] == spec.default, spec.path


def test_export_is_exact_for_a_joint_one_ulp_inside_its_limit(paper51):
    """A start 1 ulp inside joint 7's limit (254.99999999999997 deg) exports to degrees that
    read back to the same radians, so the exported file is accepted again."""
    d = paper51.to_dict()
    d["robot"]["qlim_upper_deg"][6] = 255.0
    d["initial"]["q_deg"][6] = 254.99999999999997
    sc = Scenario.from_dict(d)
    back = Scenario.from_dict(tomllib.loads(scenario_to_toml(sc)))
    assert back.q0.tobytes() == sc.q0.tobytes() and back.robot.qlim.tobytes() == sc.robot.qlim.tobytes()
    assert back.to_dict() == sc.to_dict()


def test_cli_ranges_are_the_scenarios(capsys):
    """--min-dwell accepts exactly the scenario's range [0, t_max]."""
    from ebvs_hybrid.cli.main import main

    assert main(["simulate", "paper-5.1", "--min-dwell", "31"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ebvs: error: --min-dwell") and "[0, 30]" in err
