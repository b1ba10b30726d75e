"""The data-load model: hand-computed cases, then the paper scenario's ordering."""

import numpy as np
import pytest

import ebvs_hybrid
from ebvs_hybrid.analysis.dataload import DATA_LOAD_KEYS, data_load, image_path_lengths
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.hybrid.regions import Crossing
from ebvs_hybrid.hybrid.results import SimulationResult


def fake_run(strategy="hold", size=(640, 480)):
    """Three samples over 2 s; feature 1 moves (0,0) → (3,4) → (3,4) (a 5 px path), feature
    2 moves 6 px along u and back (12 px), features 3 and 4 stay put."""
    uv = np.zeros((3, 2, 4))
    uv[1, 0, 0], uv[1, 1, 0] = 3.0, 4.0
    uv[2, :, 0] = uv[1, :, 0]
    uv[:, 0, 1] = [100.0, 106.0, 100.0]
    uv[:, :, 2:] = 50.0
    crossings = [Crossing(0.5, 1, 1, "band", "out", True), Crossing(1.5, 2, 2, "square", "in", True)]
    r = SimulationResult(
        scenario="fake",
        strategy=strategy,
        engine="sampled",
        t=np.array([0.0, 1.0, 2.0]),
        j=np.array([0, 1, 2]),
        q=np.zeros((3, 7)),
        features=uv,
        twist=np.zeros((3, 6)),
        mode=np.array(["ON", "OFF_HOLD", "ON"]),
        crossings=crossings,
        outcome="converged",
        t_final=2.0,
        frame_period=0.04,
        images_processed=20,
        frames=51,
        s_star=uv[-1],
        tolerance_px=0.5,
    )
    r.extra["image_size"] = size
    return r


def test_path_lengths():
    assert image_path_lengths(fake_run().features).tolist() == [5.0, 12.0, 0.0, 0.0]
    uv = fake_run().features.copy()
    uv[2, :, 0] = np.nan  # the last step of feature 1 is not finite: left out
    assert image_path_lengths(uv).tolist() == [5.0, 12.0, 0.0, 0.0]
    assert image_path_lengths(uv[:1]).tolist() == [0.0] * 4


def test_hand_computed_event_based_run():
    d = data_load(fake_run("hold"))
    assert tuple(d) == DATA_LOAD_KEYS
    assert d["frame_bytes"] == 640 * 480
    assert d["frame_camera_all_frames_bytes"] == 51 * 307200
    assert d["frame_camera_processed_bytes"] == 20 * 307200
    assert d["region_event_bytes"] == 2 * 8
    assert d["frame_camera_bytes"] == 20 * 307200 + 16  # processed frames + crossing messages
    # 2 · D · levels · ΣL = 2 · 10 · 1 · 17 events of 8 bytes.
    assert d["dvs_events"] == 340 and d["event_camera_bytes"] == 2720


def test_hand_computed_ibvs_and_parameters():
    d = data_load(fake_run("ibvs"), bytes_per_pixel=3, event_bytes=4, mark_diameter_px=6, contrast_levels=2)
    assert d["frame_bytes"] == 3 * 640 * 480
    assert d["frame_camera_bytes"] == d["frame_camera_all_frames_bytes"] == 51 * 3 * 640 * 480  # every frame
    assert d["dvs_events"] == 2 * 6 * 2 * 17 and d["event_camera_bytes"] == 4 * 408
    # Background activity: rate × pixels × duration on top of the marks' events.
    d = data_load(fake_run("predict", size=(16, 16)), background_rate_hz=0.5)
    assert d["frame_bytes"] == 256 and d["dvs_events"] == 340 + 0.5 * 256 * 2.0


@pytest.mark.parametrize(
    "kw",
    [
        {"bytes_per_pixel": 0},
        {"event_bytes": -8},
        {"mark_diameter_px": float("nan")},
        {"contrast_levels": "2"},
        {"background_rate_hz": -1.0},
    ],
)
def test_bad_parameters(kw):
    with pytest.raises(ModelError, match=f"^{next(iter(kw))}: got"):
        data_load(fake_run(), **kw)


def test_paper_scenario_event_based_sends_less():
    from ebvs_hybrid.scenario.definition import load_scenario

    sc = load_scenario("paper-5.2")
    loads = {s: data_load(ebvs_hybrid.simulate(sc, strategy=s, engine="sampled"), sc) for s in ("ibvs", "predict")}
    ibvs, pred = loads["ibvs"], loads["predict"]
    assert pred["frame_camera_bytes"] < ibvs["frame_camera_bytes"]
    assert ibvs["frame_camera_bytes"] == ibvs["frames"] * 307200
    # The event camera sends orders of magnitude less than the frame camera.
    for d in loads.values():
        assert 0 < d["event_camera_bytes"] < d["frame_camera_bytes"] / 100
        assert d["dvs_events"] == pytest.approx(2 * 10 * sum(d["path_length_px"]))
