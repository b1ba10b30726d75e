"""The [sensor] table: defaults, the round trip through TOML, one-line errors naming the field."""

import pytest

from ebvs_hybrid.cli.main import main
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.model.sensor import Sensor, SensorModel
from ebvs_hybrid.scenario.definition import Scenario, load_scenario, scenario_to_toml


def test_defaults_are_a_frame_camera():
    s = load_scenario("paper-5.2").sensor
    assert s.kind is Sensor.FRAME and s.contrast_threshold == 0.2 and s.render_step_s == 0.001
    assert SensorModel(mark_contrast=0.5).edge_levels == 3  # ⌊ln 2 / 0.2⌋, not 2 by rounding


def test_round_trip():
    sc = load_scenario("paper-5.2")
    s2 = sc.replace(sensor=SensorModel(kind="event-camera", contrast_threshold=0.15, wake_px=3.0, noise_seed=7))
    back = Scenario.from_dict(s2.to_dict())
    assert back.sensor == s2.sensor


@pytest.mark.parametrize(
    "table, field",
    [
        ({"contrast_threshold": 0.0}, "sensor.contrast_threshold"),
        ({"contrast_threshold": -0.1}, "sensor.contrast_threshold"),
        ({"render_step_s": 0.05}, "sensor.render_step_s"),  # longer than the 0.04 s frame
        ({"render_step_s": 0.0015}, "sensor.render_step_s"),  # does not divide the frame
        ({"mark_diameter_m": 0.09}, "sensor.mark_diameter_m"),  # off the 0.2 m plate
        ({"plate_size_m": 0.1}, "sensor.mark_diameter_m"),
        ({"mark_contrast": 1.0}, "sensor.mark_contrast"),
        ({"refractory_s": -1.0}, "sensor.refractory_s"),
        ({"wake_px": 0}, "sensor.wake_px"),
        ({"noise_seed": -1}, "sensor.noise_seed"),
        ({"kind": "sonar"}, "sensor.kind"),
        ({"bogus": 1}, "sensor.bogus"),
    ],
)
def test_bad_settings_are_one_line_errors(tmp_path, capsys, table, field):
    sc = load_scenario("paper-5.2")
    d = sc.to_dict()
    d["sensor"] = {"kind": "event-camera", **table}
    with pytest.raises(ModelError) as e:
        Scenario.from_dict(d)
    assert e.value.field == field and "\n" not in str(e.value)
    # the same through the command line: exit 2, one line naming the field, no traceback
    import tomli_w

    p = tmp_path / "s.toml"
    p.write_text(tomli_w.dumps(d))
    code = main(["simulate", str(p), "--engine", "sampled"])
    err = capsys.readouterr().err
    assert code == 2 and field in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_a_frame_camera_renders_nothing():
    sc = load_scenario("paper-5.2").replace(sensor=SensorModel(render_step_s=0.05, mark_diameter_m=0.5))
    assert sc.sensor.render_step_s == 0.05  # unchecked against the frame: no render
    with pytest.raises(ModelError, match="sensor.render_step_s"):
        sc.replace(sensor=SensorModel(kind="event-camera", render_step_s=0.05))


def test_event_camera_on_the_continuous_engine(capsys):
    code = main(["simulate", "paper-5.2", "--sensor", "event-camera", "--strategy", "predict"])  # its wake guard
    assert code == 0 and "converged" in capsys.readouterr().out


def test_export_keeps_the_sensor():
    sc = load_scenario("paper-5.2").replace(sensor=SensorModel(kind="event-camera"))
    assert "[sensor]" in scenario_to_toml(sc)
    assert "[sensor]" not in scenario_to_toml(load_scenario("paper-5.2"))  # the default stays implicit


def test_event_camera_is_refused_by_the_batch():
    from ebvs_hybrid.engines.sampled.batch import simulate_batch

    sc = load_scenario("paper-5.2").replace(sensor=SensorModel(kind="event-camera"))
    with pytest.raises(ModelError, match="sensor.kind"):
        simulate_batch(sc, n=2, strategy="predict")
