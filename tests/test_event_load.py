"""Data load measured: the three channels per strategy, the analytic estimate beside the
emulated stream."""

from ebvs_hybrid.analysis.event_load import EVENT_LOAD_KEYS, event_load_row


def test_row_orders_the_channels():
    row = event_load_row("paper-5.2", "predict")
    assert tuple(row) == EVENT_LOAD_KEYS
    # every frame > the seed's scheme (frames only in ON) > the event camera's encoded stream
    assert row["frame_camera_all_frames_bytes"] > row["seed_scheme_bytes"] > row["event_camera_bytes"] > 0
    assert 0.9 < row["events_ratio"] < 1.0 and row["bytes_ratio"] < 1.0  # LZ4 packs an event below 8 bytes
