"""The emulated event camera: no motion no event, the edges' polarities, the contrast-threshold
count against the swept area, interpolated timestamps, the refractory period, seeded noise."""

import numpy as np
import pytest

from ebvs_hybrid.model.camera import PinholeCamera
from ebvs_hybrid.model.event_camera import EventCamera, disc_cover, render_log_intensity
from ebvs_hybrid.model.sensor import SensorModel

CAM = PinholeCamera(550.0, 550.0, 320.0, 240.0, 640, 480)


def sweep(model, speed_px_s, duration=0.2, r=5.0, steps_per_ms=1, start=(100.0, 200.0)):
    """A disc of radius r moving right at speed_px_s, rendered every 1/steps_per_ms ms."""
    cam = EventCamera(model, CAM, 0.0, np.array([[start[0]], [start[1]]]), np.array([r]))
    n = int(round(duration * 1000 * steps_per_ms))
    t = np.linspace(0.0, duration, n + 1)
    centres = np.zeros((n + 1, 2, 1))
    centres[:, 0, 0] = start[0] + speed_px_s * t
    centres[:, 1, 0] = start[1]
    radii = np.full((n + 1, 1), r)
    ev = np.concatenate([cam.advance(t[i : i + 41], centres[i : i + 41], radii[i : i + 41]) for i in range(0, n, 40)])
    return cam, ev, t


def test_cover_is_the_disc_area():
    ys, xs = np.mgrid[0:40, 0:40]
    a = disc_cover(xs.ravel(), ys.ravel(), np.array([[[20.3], [19.6]]]), np.array([[7.5]]))
    assert a.sum() == pytest.approx(np.pi * 7.5**2, rel=0.01)
    assert set(np.unique(np.round(a, 6))) - {0.0, 1.0}  # anti-aliased: partial pixels on the edge


def test_nothing_moves_no_event():
    cam, ev, _ = sweep(SensorModel(kind="event-camera"), 0.0)
    assert len(ev) == 0 and cam.count == 0


def test_count_polarity_and_time_order():
    model = SensorModel(kind="event-camera")
    cam, ev, t = sweep(model, 200.0)
    L = 200.0 * 0.2  # px swept
    analytic = 2 * 10.0 * model.edge_levels * L  # 2·D·levels·L (analysis/dataload.py)
    assert len(ev) == pytest.approx(analytic, rel=0.1)
    # the leading edge darkens (OFF), the trailing one brightens (ON), as many of each
    assert abs(int(ev["polarity"].sum()) - int((~ev["polarity"]).sum())) <= 0.02 * len(ev)
    ts = ev["timestamp"]
    assert np.all(np.diff(ts) >= 0) and ts[0] >= 0 and ts[-1] <= 200_000
    # interpolated in time: not only on the render steps' microseconds
    assert np.mean(ts % 1000 != 0) > 0.5
    # an OFF event sits ahead of the centre, an ON one behind it, at its time
    centre = 100.0 + 200.0 * ts * 1e-6
    x = ev["x"] + 0.5
    assert np.mean(x[~ev["polarity"]] > centre[~ev["polarity"]]) > 0.95
    assert np.mean(x[ev["polarity"]] < centre[ev["polarity"]]) > 0.95


def test_render_step_changes_little():
    model = SensorModel(kind="event-camera")
    _, coarse, _ = sweep(model, 200.0)
    _, fine, _ = sweep(SensorModel(kind="event-camera", render_step_s=0.0005), 200.0, steps_per_ms=2)
    assert len(fine) == pytest.approx(len(coarse), rel=0.02)


def test_refractory_drops_events():
    _, free, _ = sweep(SensorModel(kind="event-camera"), 2000.0)  # 2 px a step: several levels at once
    _, held, _ = sweep(SensorModel(kind="event-camera", refractory_s=0.002), 2000.0)
    assert len(held) < 0.8 * len(free)


def test_noise_is_seeded():
    m = SensorModel(kind="event-camera", background_rate_hz=0.5, noise_seed=3)
    _, a, _ = sweep(m, 0.0, duration=0.04)
    _, b, _ = sweep(m, 0.0, duration=0.04)
    _, c, _ = sweep(SensorModel(kind="event-camera", background_rate_hz=0.5, noise_seed=4), 0.0, duration=0.04)
    assert len(a) > 0 and np.array_equal(a, b) and not np.array_equal(a, c)
    assert len(a) == pytest.approx(0.5 * 640 * 480 * 0.04, rel=0.1)


def test_log_intensity_of_a_mark():
    L = render_log_intensity(np.array([50]), np.array([50]), np.array([[[50.5], [50.5]]]), np.array([[4.0]]), 0.5)
    assert L[0, 0] == pytest.approx(np.log(0.5))
