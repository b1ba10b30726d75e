"""ebvs_hybrid.analysis.sweep_files: every read of a user's sweep file ends in rows or one line (issue 12)."""

from __future__ import annotations

from pathlib import Path

import pytest

from ebvs_hybrid.analysis.sweep import LocalExecutor, sweep
from ebvs_hybrid.analysis.sweep_files import COLUMNS, Lines, csv_records, iter_results, read_results, write_results
from ebvs_hybrid.cli import main as cli
from ebvs_hybrid.errors import ModelError


@pytest.fixture(scope="module")
def rows(tmp_path_factory):
    return sweep(
        "paper-5.2", 2, 1, "hold,ibvs", tmp_path_factory.mktemp("s") / "s.csv", LocalExecutor(1), progress=False
    )


def with_strategy(good: bytes, cell: bytes) -> bytes:
    head, first, *rest = good.split(b"\n")
    cells = first.split(b",")
    cells[1] = cell
    return b"\n".join([head, b",".join(cells), *rest])


@pytest.mark.parametrize(
    "cell, where, what",
    [
        (b"ho\xffld", "line 2", "UTF-8"),
        (b"h" * 200_000, "line 2", "at most 131072 bytes"),
        (b"$\\frac{a$", "line 2", "registered strategy"),  # never reaches mathtext
        (b"x" * 5000, "line 2", "at most 4096 characters"),
    ],
)
def test_a_bad_csv_is_one_error_naming_its_line(tmp_path, rows, cell, where, what, capsys):
    good = tmp_path / "good.csv"
    write_results(rows, good)
    bad = tmp_path / "bad.csv"
    bad.write_bytes(with_strategy(good.read_bytes(), cell))
    with pytest.raises(ModelError, match=what) as info:
        read_results(bad)
    assert where in str(info.value) and "\n" not in str(info.value)
    rc = cli.main(["report", str(bad), "--out", str(tmp_path / "r.html")])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("ebvs: error: results") and len(err.splitlines()) == 1
    assert not (tmp_path / "r.html").exists()


def test_parquet_with_string_columns_is_one_line(tmp_path, rows):
    import pyarrow as pa
    import pyarrow.parquet as pq

    p = tmp_path / "s.parquet"
    pq.write_table(pa.table({c: pa.array([str(r[c]) for r in rows]) for c in COLUMNS}), p)
    with pytest.raises(ModelError, match="row 0"):
        read_results(p)
    write_results(rows, p)  # the real thing reads back
    assert len(read_results(p)) == len(rows)


def test_leading_comment_lines_are_skipped_and_counted(tmp_path, rows):
    p = tmp_path / "c.csv"
    write_results(rows, p)
    text = p.read_bytes()
    p.write_bytes(b"# a note\n# another\n" + text)
    assert len(read_results(p)) == len(rows)
    p.write_bytes(b"# a note\n" + with_strategy(text, b"\xff"))
    with pytest.raises(ModelError, match=r"\(line 3"):
        read_results(p)


def test_a_file_name_that_is_not_utf8_is_one_line(tmp_path, rows, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a short path: a value over 80 characters is shortened in the message
    name = Path("bad\udcff.csv")  # an undecodable byte, as os.fsdecode gives it
    write_results(rows, name)
    rc = cli.main(["report", str(name), "--out", str(tmp_path / "r.html")])
    err = capsys.readouterr().err
    assert rc == 2 and "\\udcff" in err and len(err.splitlines()) == 1


def test_rows_stream_one_at_a_time_with_their_byte_ranges(tmp_path, rows):
    """iter_results gives read_results' rows (Parquet a batch at a time); csv_records gives
    each row with the bytes of its line, so a resume can read a chunk's lines again."""
    from helpers import rows_equal

    write_results(rows, tmp_path / "r.parquet")
    batched = list(iter_results(tmp_path / "r.parquet", batch=1))
    assert rows_equal(batched, rows) and rows_equal(list(iter_results(tmp_path / "r.parquet")), rows)
    write_results(rows, tmp_path / "r.csv")
    data = (tmp_path / "r.csv").read_bytes()
    with open(tmp_path / "r.csv", "rb") as fh:
        got = list(csv_records(Lines(fh, "r.csv")))
    assert rows_equal([r for r, _, _ in got], rows)
    assert [data[a:b] for _, a, b in got] == data.splitlines(keepends=True)[1:]
