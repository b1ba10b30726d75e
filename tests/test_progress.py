"""Progress on stderr (ebvs_hybrid.progress): a bar on a terminal, lines every few seconds
elsewhere, nothing with --quiet."""

import io
import os
import re
import subprocess
import sys

import pytest

from ebvs_hybrid.progress import DEFAULT_INTERVAL_S, ENV, Lines, bar, interval, notes

LINE = re.compile(r"^sweep paper-5\.2: (\d+)/4 runs \(\d+\.\d%\), [0-9.e+]+ runs/s, \d+ s$")


def test_lines_say_done_total_and_rate():
    out = io.StringIO()
    with bar(total=10, desc="work", show=True, stream=out, interval_s=0.0) as b:
        assert isinstance(b, Lines)  # a StringIO is no terminal
        for _ in range(4):
            b.update()
    lines = out.getvalue().splitlines()
    assert len(lines) == 4
    assert re.match(r"^work: 4/10 runs \(40\.0%\), [0-9.e+]+ runs/s, \d+ s$", lines[-1]), lines[-1]


def test_no_line_within_the_interval_and_none_when_interrupted():
    out = io.StringIO()
    with bar(total=10, desc="work", show=True, stream=out, interval_s=3600.0) as b:
        b.update(10)
    assert out.getvalue() == ""
    out = io.StringIO()
    with pytest.raises(KeyboardInterrupt), bar(total=10, desc="w", show=True, stream=out, interval_s=0.0) as b:
        b.update()
        b.every = 3600.0
        b.update()
        raise KeyboardInterrupt
    lines = out.getvalue().splitlines()
    assert len(lines) == 1 and lines[0].startswith("w: 1/10 runs")  # no last line: the command says it


def test_last_line_when_the_count_moved_since():
    out = io.StringIO()
    b = Lines(total=5, desc="x", stream=out, interval_s=0.0)
    b.update()
    b.every = 3600.0
    b.update(4)
    b.close()
    assert [line.split(",")[0] for line in out.getvalue().splitlines()] == [
        "x: 1/5 runs (20.0%)",
        "x: 5/5 runs (100.0%)",
    ]


def test_iterating_counts_each_item():
    out = io.StringIO()
    with bar(["a", "b"], desc="it", show=True, stream=out, interval_s=0.0) as b:
        assert list(b) == ["a", "b"]
    assert [line.split(",")[0] for line in out.getvalue().splitlines()] == [
        "it: 1/2 runs (50.0%)",
        "it: 2/2 runs (100.0%)",
    ]


def test_hidden_writes_nothing():
    out = io.StringIO()
    with bar(total=3, desc="work", show=False, stream=out, interval_s=0.0) as b:
        b.update(3)
    assert out.getvalue() == ""
    assert notes(False) is None


def test_interval_from_the_environment(monkeypatch):
    monkeypatch.setenv(ENV, "0.25")
    assert interval() == 0.25
    for bad in ("0", "-1", "nan", "inf", "soon"):
        monkeypatch.setenv(ENV, bad)
        assert interval() == DEFAULT_INTERVAL_S


def _sweep(tmp_path, *extra):
    env = {**os.environ, ENV: "0.01"}
    argv = ["sweep", "paper-5.2", "--n", "2", "--strategies", "hold,predict", "--workers", "1"]
    argv += ["--out", str(tmp_path / "s.csv"), *extra]
    code = "import sys; from ebvs_hybrid.cli.main import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, env=env, timeout=300)


def test_a_command_on_a_pipe_writes_lines_and_none_when_quiet(tmp_path):
    """stderr to a pipe (no terminal): the sweep says done/total and the rate, every
    EBVS_PROGRESS_INTERVAL seconds; with --quiet, nothing."""
    p = _sweep(tmp_path)
    assert p.returncode == 0, p.stderr
    lines = p.stderr.splitlines()
    assert lines and all(LINE.match(line) for line in lines), p.stderr
    counts = [int(LINE.match(line).group(1)) for line in lines]
    assert counts == sorted(counts) and counts[-1] == 4
    (tmp_path / "s.csv").unlink()
    q = _sweep(tmp_path, "--quiet")
    assert q.returncode == 0 and q.stderr == ""


def test_announce_names_one_long_step_at_once():
    out = io.StringIO()
    with bar(total=1, desc="report: building the figures", show=True, stream=out, interval_s=3600.0, announce=True):
        assert out.getvalue() == "report: building the figures\n"
