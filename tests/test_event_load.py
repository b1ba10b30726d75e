"""Data load measured: the three channels per strategy, the analytic estimate beside the
emulated stream, and the `ebvs dataload` command's files and errors."""

import json

import pytest

from ebvs_hybrid.analysis.event_load import EVENT_LOAD_KEYS, event_load_row
from ebvs_hybrid.cli.main import main


def test_row_orders_the_channels():
    row = event_load_row("paper-5.2", "predict")
    assert tuple(row) == EVENT_LOAD_KEYS
    # every frame > the seed's scheme (frames only in ON) > the event camera's encoded stream
    assert row["frame_camera_all_frames_bytes"] > row["seed_scheme_bytes"] > row["event_camera_bytes"] > 0
    assert 0.9 < row["events_ratio"] < 1.0 and row["bytes_ratio"] < 1.0  # LZ4 packs an event below 8 bytes


def test_command_writes_table_streams_and_figures(tmp_path, capsys):
    out = tmp_path / "dl"
    assert main(["dataload", "paper-5.2", "--strategies", "hold", "--json", "--out", str(out)]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["strategy"] for r in rows] == ["hold"]
    names = sorted(p.name for p in out.iterdir())
    assert names == ["accumulated_hold.png", "dataload.json", "event_rate_hold.png", "events_hold.aedat4"]
    assert (out / "events_hold.aedat4").stat().st_size == rows[0]["event_camera_bytes"]


@pytest.mark.parametrize("bad", ["nope", ",", "ibvs,zig"])
def test_bad_strategies_one_line(capsys, bad):
    assert main(["dataload", "paper-5.2", "--strategies", bad]) == 2
    err = capsys.readouterr().err
    assert "--strategies" in err and len(err.strip().splitlines()) == 1
