"""What the commands print and write (cli/output.py): strict JSON with non-finite numbers as
null, and the trajectory / crossing CSVs of a real short run read back by the csv module."""

from __future__ import annotations

import csv
import io
import json
import math

import numpy as np
import pytest

import ebvs_hybrid
from ebvs_hybrid.cli.output import TABLE_COLUMNS, crossings_csv, dumps, format_table, trajectory_csv


def strict(text):
    """Parsed by a JSON reader that refuses NaN and Infinity (they are not JSON)."""

    def refuse(name):
        raise ValueError(name)

    return json.loads(text, parse_constant=refuse)


def test_dumps_turns_every_non_finite_number_into_null():
    obj = {
        "a": math.nan,
        "b": [1.5, -math.inf, {"c": math.inf}],
        "t": (math.nan, 2),
        "np64": np.float64("nan"),
        "np32": np.float32("inf"),
        "arr": np.array([1.0, np.nan, -np.inf]),
        "i": np.int64(3),
        "ok": "NaN",
    }
    got = strict(dumps(obj))
    assert got == {
        "a": None,
        "b": [1.5, None, {"c": None}],
        "t": [None, 2],
        "np64": None,
        "np32": None,
        "arr": [1.0, None, None],
        "i": 3,
        "ok": "NaN",
    }
    with pytest.raises(TypeError):
        dumps({"x": object()})


@pytest.fixture(scope="module")
def short_run():
    sc = ebvs_hybrid.load_scenario("paper-5.1").replace(t_max=3.0)
    return ebvs_hybrid.simulate(sc, strategy="hold", engine="sampled")


def test_the_trajectory_csv_is_the_result_exactly(short_run):
    r = short_run
    rows = list(csv.reader(io.StringIO(trajectory_csv(r))))
    N = r.features.shape[2]
    header = ["t", "j", "mode", *[f"q{i}" for i in range(1, 8)]]
    header += [f"{c}{i}" for i in range(1, N + 1) for c in "uv"] + ["vx", "vy", "vz", "wx", "wy", "wz"]
    header += [f"qd_cmd{i}" for i in range(1, 8)] + [f"qd{i}" for i in range(1, 8)]
    assert rows[0] == header and len(rows) == len(r.t) + 1
    body = rows[1:]
    assert [float(x[0]) for x in body] == list(r.t)  # repr: every float read back exactly
    assert [int(x[1]) for x in body] == list(r.j) and [x[2] for x in body] == list(r.mode)
    num = np.array([[float(v) for v in x[3:]] for x in body])
    np.testing.assert_array_equal(num[:, :7], r.q)
    np.testing.assert_array_equal(num[:, 7 : 7 + 2 * N : 2], r.features[:, 0, :])  # u1, u2, ...
    np.testing.assert_array_equal(num[:, 8 : 8 + 2 * N : 2], r.features[:, 1, :])
    np.testing.assert_array_equal(num[:, -20:-14], r.twist)
    commanded, performed = r.joint_rates()
    np.testing.assert_array_equal(num[:, -14:-7], commanded)
    np.testing.assert_array_equal(num[:, -7:], performed)


def test_the_crossings_csv_and_the_metrics_json(short_run):
    r = short_run
    rows = list(csv.DictReader(io.StringIO(crossings_csv(r))))
    assert len(rows) == len(r.crossings) > 0
    for row, c in zip(rows, r.crossings):
        assert float(row["t"]) == c.t and int(row["j"]) == c.j and int(row["feature"]) == c.feature
        assert (row["region"], row["direction"], row["event"]) == (c.region, c.direction, str(int(c.event)))
    m = strict(dumps(r.metrics))
    assert m["n_crossings"] == len(r.crossings) and m["strategy"] == "hold" and m["outcome"] == r.outcome


def test_the_table_has_a_column_per_field_and_escapes_names():
    row = {k: 1.0 for k, _, _ in TABLE_COLUMNS} | {"scenario": "evil\x1b[2J", "strategy": "hold"}
    row["final_error_px"] = None
    lines = format_table([row]).splitlines()
    assert lines[0].split() == [h for _, h, _ in TABLE_COLUMNS]
    assert "\x1b" not in lines[1] and "evil\\x1b[2J" in lines[1] and lines[1].split()[-2] == "-"
