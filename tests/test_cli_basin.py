"""ebvs_hybrid.cli.basin: ``ebvs basin`` writes one figure per strategy and basin.csv; bad
input is one line naming the flag, exit 2, nothing written."""

from __future__ import annotations

import csv

import pytest

from ebvs_hybrid.cli import main as cli


def test_basin_writes_the_figures_and_the_csv(tmp_path, capsys):
    out = tmp_path / "maps"
    argv = ["basin", "paper-5.1", "--joints", "2,4", "--range", "20", "--grid", "5", "--strategies", "hold,ibvs"]
    assert cli.main([*argv, "--out", str(out), "--metric", "margin"]) == 0
    line = capsys.readouterr().out.strip().splitlines()
    assert len(line) == 1 and "5x5 starts over joints 2,4" in line[0] and "hold " in line[0]
    assert sorted(p.name for p in out.iterdir()) == ["basin.csv", "basin_hold.png", "basin_ibvs.png"]
    with open(out / "basin.csv") as fh:
        assert len(list(csv.DictReader(fh))) == 50


@pytest.mark.parametrize(
    "args, flag",
    [
        (["--joints", "0,4"], "--joints"),
        (["--joints", "2,9"], "--joints"),
        (["--joints", "4,4"], "--joints"),
        (["--grid", "1"], "--grid"),
        (["--grid", "100000"], "--grid"),
        (["--metric", "colour"], "--metric"),
        (["--range", "0"], "--range"),
        (["--range", "-5"], "--range"),
        (["--engine", "warp"], "--engine"),
        (["--strategies", "ibvs,teleport"], "--strategies"),
    ],
)
def test_bad_input_is_one_line_naming_the_flag(tmp_path, capsys, args, flag):
    out = tmp_path / "maps"
    rc = cli.main(["basin", "paper-5.1", "--grid", "3", *args, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("ebvs: error:") and len(err.strip().splitlines()) == 1
    assert flag in err and not out.exists()
