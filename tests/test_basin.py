"""ebvs_hybrid.analysis.basin: the grid of starts, its checks, and cells that are the sweep's
rows of those starts."""

from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest

from ebvs_hybrid.analysis.basin import (
    BASIN_COLUMNS,
    Metric,
    basin,
    basin_csv,
    check_grid,
    check_joints,
    check_range,
    grid_offsets,
    grid_starts,
    most_grid,
)
from ebvs_hybrid.analysis.sweep_rows import run_one
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.scenario.definition import load_scenario


def test_grid_starts_offset_joints_i_and_j_only_row_a_times_g_plus_b():
    q0 = np.arange(7.0) / 10
    qs = grid_starts(q0, (2, 4), 10.0, 3)
    assert qs.shape == (9, 7)
    d = np.radians([-10.0, 0.0, 10.0])
    for a in range(3):
        for b in range(3):
            want = q0.copy()
            want[1] += d[a]
            want[3] += d[b]
            np.testing.assert_array_equal(qs[a * 3 + b], want)
    np.testing.assert_array_equal(grid_offsets(30.0, 4), [-30.0, -10.0, 10.0, 30.0])


@pytest.mark.parametrize("text", ["0,4", "2,8", "3,3", "2", "2,4,5", "a,b", ""])
def test_bad_joints_are_refused(text):
    with pytest.raises(ModelError, match="joints"):
        check_joints(text, 7)


@pytest.mark.parametrize("value", [0, -1, "nan", "inf", 400, "x"])
def test_bad_ranges_are_refused(value):
    with pytest.raises(ModelError, match="range"):
        check_range(value)


@pytest.mark.parametrize("value", [1, 0, -3, "2.5", "x", True, "10000000"])
def test_bad_grids_are_refused(value):
    with pytest.raises(ModelError, match="grid"):
        check_grid(value)


def test_the_grid_bound_is_the_batchs():
    from ebvs_hybrid.engines.work import batch_capacity

    cap = batch_capacity()
    assert cap is None or most_grid() ** 2 <= max(4, cap)
    assert check_grid(str(most_grid())) == most_grid() and check_grid(2) == 2


@pytest.fixture(scope="module")
def small():
    return basin("paper-5.1", "2,4", 25.0, 4, "hold,ibvs")


def test_cells_are_the_single_runs_of_the_grid_starts(small):
    sc = load_scenario("paper-5.1")
    qs = grid_starts(sc.q0, (2, 4), 25.0, 4)
    assert list(small.cells) == ["hold", "ibvs"] and all(len(v) == 16 for v in small.cells.values())
    for k in (0, 5, 10, 15):
        one = run_one("paper-5.1", k, qs[k], "hold")
        cell = small.cells["hold"][k]
        assert (cell["a"], cell["b"]) == divmod(k, 4)
        for col in ("outcome", "converged", "n_events", "t_converge", "min_border_margin_px"):
            x, y = one[col], cell[col]
            assert x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y)), col
    assert small.desired_deg == pytest.approx(tuple(np.degrees(sc.q_star - sc.q0)[[1, 3]]))
    outcomes = small.values("hold", Metric.OUTCOME)
    assert outcomes.shape == (4, 4) and outcomes[0, 0] == small.cells["hold"][0]["outcome"]
    times = small.values("hold", "time")
    assert np.isnan(times[outcomes != "converged"]).all() and (times[outcomes == "converged"] > 0).all()
    assert {"converged", "invalid_start"} <= set(outcomes.flat)  # both on this grid


def test_basin_csv_has_a_line_per_strategy_and_cell(small):
    rows = list(csv.DictReader(io.StringIO(basin_csv(small))))
    assert len(rows) == 32 and list(rows[0]) == BASIN_COLUMNS
    assert rows[0]["strategy"] == "hold" and rows[16]["strategy"] == "ibvs"
    assert float(rows[5]["offset_i_deg"]) == pytest.approx(-25 + 50 / 3) and rows[5]["joint_j"] == "4"
    assert {r["converged"] for r in rows} <= {"true", "false"}


def test_the_continuous_engine_too():
    b = basin("paper-5.2", (1, 2), 1.0, 2, "ibvs", engine="continuous")
    assert b.engine == "continuous" and len(b.cells["ibvs"]) == 4
    with pytest.raises(ModelError, match="engine"):
        basin("paper-5.2", (1, 2), 1.0, 2, "ibvs", engine="warp")
