"""The event tracker follows a disc from its events alone: no lag at a constant speed, and
a disc at rest keeps its position."""

import numpy as np
import pytest

from ebvs_hybrid.model.camera import PinholeCamera
from ebvs_hybrid.model.event_camera import EventCamera
from ebvs_hybrid.model.event_tracker import MarkTracker
from ebvs_hybrid.model.sensor import SensorModel

CAM = PinholeCamera(550.0, 550.0, 320.0, 240.0, 640, 480)


@pytest.mark.parametrize("speed", [(30.0, 0.0), (300.0, -150.0), (5.0, 5.0)])
def test_tracks_a_moving_disc(speed):
    r, T = 5.0, 0.04
    start = np.array([200.0, 200.0])
    cam = EventCamera(SensorModel(kind="event-camera"), CAM, 0.0, start[:, None], np.array([r]))
    tr = MarkTracker(start[:, None], np.array([r]))
    errs = []
    for k in range(25):
        t = k * T + np.linspace(0.0, T, 41)
        centres = (start[None, :] + t[:, None] * np.array(speed)[None, :])[:, :, None]
        ev = cam.advance(t, centres, np.full((41, 1), r))
        uv = tr.update(ev, t[-1], np.array([r]))
        errs.append(np.max(np.abs(uv[:, 0] - centres[-1, :, 0])))
    assert max(errs[3:]) < 0.6  # px, once it has the speed
    assert max(errs) < 1.5


def test_rest_keeps_the_position():
    tr = MarkTracker(np.array([[10.0, 50.0], [20.0, 60.0]]), np.array([3.0, 3.0]))
    none = np.zeros(0, dtype=[("timestamp", "<i8"), ("x", "<i2"), ("y", "<i2"), ("polarity", "?")])
    for k in range(1, 5):
        uv = tr.update(none, 0.04 * k, np.array([3.0, 3.0]))
    assert uv.tolist() == [[10.0, 50.0], [20.0, 60.0]]
