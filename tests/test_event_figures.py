"""The event camera's figures: the accumulated image of a window and the event rate with
the ON/OFF spans shaded."""

import numpy as np
import pytest

import ebvs_hybrid
from ebvs_hybrid.analysis.event_load import with_event_camera
from ebvs_hybrid.report.event_figures import accumulated_events, event_rate, figure_window


@pytest.fixture(scope="module")
def run():
    return ebvs_hybrid.simulate(with_event_camera("paper-5.2"), strategy="predict", engine="sampled")


def test_accumulated_image_shows_the_window(run):
    t0, t1 = figure_window(run)
    assert (t0, t1) == pytest.approx((0.12, 0.6))  # the OFF span
    fig = accumulated_events(run, t0, t1)
    (img,) = [a for a in fig.axes[0].get_images() if a.get_gid() == "accumulated"]
    rgb = np.asarray(img.get_array())
    assert rgb.shape == (480, 640, 3) and (rgb < 1).any()
    ev = run.extra["event_camera"].events()
    n = int(((ev["timestamp"] >= t0 * 1e6) & (ev["timestamp"] < t1 * 1e6)).sum())
    assert f"{n} events" in fig.axes[0].get_title()


def test_rate_has_spans_and_events(run):
    fig = event_rate(run)
    ax = fig.axes[0]
    gids = [p.get_gid() for p in ax.patches]
    assert gids.count("off-span") == 1 and gids.count("on-span") == 2
    assert sum(1 for ln in ax.lines if ln.get_gid() == "event-line") == len(run.events)


def test_frame_camera_run_is_refused():
    r = ebvs_hybrid.simulate("paper-5.2", strategy="predict", engine="sampled")
    with pytest.raises(ValueError, match="event camera"):
        event_rate(r)
