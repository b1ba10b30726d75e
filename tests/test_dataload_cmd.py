"""`ebvs dataload`: the table, the files it writes and its one-line errors."""

import json

import pytest

from ebvs_hybrid.cli.main import main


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
