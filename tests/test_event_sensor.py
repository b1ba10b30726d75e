"""The sampled engine's event camera: its projection is the plant's, the interval's joints
are the frame loop's straight line (the servo's path when the rate is a state), and a run's
stream is the same run after run."""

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


def test_path_within_a_frame_is_the_servos_with_a_lag():
    sc = load_scenario("paper-5.2").replace(lag_s=0.02, acceleration=True, sensor=SensorModel(kind="event-camera"))
    aut = Automaton(sc, "predict")
    plant, loop, T = aut.plant, EventSensorLoop(aut, sc.q0), sc.frame_period
    q_a, w_a = sc.q0, np.zeros(sc.q0.shape[0])  # the arm at rest: the rates ramp and lag
    v = aut.on_twist(plant.observe(q_a))
    qd_c = plant.commanded_rates(q_a, v)
    q_b = q_a + plant.servo_step(w_a, qd_c, T)[1]  # the engine's step
    h = T * np.arange(loop.steps + 1) / loop.steps
    Q = loop.path(q_a, q_b, h, (w_a, v))
    # the oracle: RK4 on the servo's ODE (q' = w, w' = servo_rate), not its closed form
    y, n, dt, ref = np.concatenate([q_a, w_a]), q_a.shape[0], T / 4000, [q_a]
    f = lambda y: np.concatenate([y[n:], plant.servo_rate(y[n:], qd_c)])
    for i in range(4000):
        k1 = f(y)
        k2 = f(y + dt / 2 * k1)
        k3 = f(y + dt / 2 * k2)
        k4 = f(y + dt * k3)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if (i + 1) % (4000 // loop.steps) == 0:
            ref.append(y[:n].copy())
    ref = np.array(ref)
    assert np.abs(Q - ref).max() < 1e-7 and np.array_equal(Q[-1], q_b)
    line = loop.path(q_a, q_b, h)
    assert np.abs(line - ref).max() > 1e-3  # the straight line is the wrong path here (rad)


def test_run_with_the_servo_traces_the_frames():
    sc = load_scenario("paper-5.2").replace(lag_s=0.02, sensor=SensorModel(kind="event-camera"), t_max=0.4)
    r = simulate(sc, strategy="predict", engine="sampled")
    e = r.extra["event_camera"]
    assert len(e.frame_t) == r.frames and e.events_count > 0 and max(e.errors[-1]) < 2.0
