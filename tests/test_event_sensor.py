"""The sampled engine's event camera: its projection is the plant's, the interval's joints
are the frame loop's straight line, and a run's stream is the same run after run."""

import numpy as np

from ebvs_hybrid.engines.api import simulate
from ebvs_hybrid.engines.sampled.event_sensor import EventSensorLoop
from ebvs_hybrid.hybrid.automaton import Automaton
from ebvs_hybrid.model.sensor import SensorModel
from ebvs_hybrid.scenario.definition import load_scenario


def test_projection_is_the_plants():
    sc = load_scenario("moving-target")
    aut = Automaton(sc, "predict")
    loop = EventSensorLoop(aut, sc.q0)
    qs = np.linspace(sc.q0, sc.q_star, 4)
    ts = np.array([0.0, 0.25, 0.5, 1.0])  # the target moves from 0.2 s on
    uv, r = loop.project(ts, qs)
    for k in range(4):
        obs = aut.plant.observe(qs[k], ts[k])
        assert np.abs(uv[k] - obs.uv).max() < 1e-9
        assert np.allclose(r[k], sc.camera.fx * sc.sensor.mark_diameter_m / 2 / obs.Z)


def test_run_is_reproducible_and_traced_at_the_frames():
    sc = load_scenario("paper-5.2").replace(sensor=SensorModel(kind="event-camera", background_rate_hz=0.01))
    a = simulate(sc, strategy="hold", engine="sampled")
    b = simulate(sc, strategy="hold", engine="sampled")
    ea, eb = a.extra["event_camera"], b.extra["event_camera"]
    assert np.array_equal(ea.events(), eb.events())
    assert len(ea.frame_t) == a.frames and ea.frame_t[-1] == a.t[-1]
    assert sum(ea.frame_events) == ea.events_count
