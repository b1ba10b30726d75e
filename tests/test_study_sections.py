"""ebvs_hybrid.report.study_sections: the sweep page's sections on hand-made rows."""

import math
import re

import numpy as np

from ebvs_hybrid.analysis.sweep import DQ_COLUMNS
from ebvs_hybrid.report.study_sections import basin, finite, outcomes, pick_components, summary


def _row(run, converged, dq, strategy="hold"):
    r = dict(run=run, strategy=strategy, converged=converged, outcome="converged" if converged else "joint_limit")
    r.update({c: 0.1 * (j + 1) for j, c in enumerate(DQ_COLUMNS)})
    r.update(dq)
    r["dq_norm_deg"] = float(np.linalg.norm([r[c] for c in DQ_COLUMNS]))
    return r


def test_pick_components_finds_the_two_that_separate_success():
    rows = [_row(i, True, {"dq3_deg": 0.1 * i, "dq5_deg": -0.1 * i}) for i in range(5)]
    rows += [_row(5 + i, False, {"dq3_deg": 5 + i, "dq5_deg": -6 - i}) for i in range(5)]
    assert pick_components(rows) == ("dq3_deg", "dq5_deg")
    assert pick_components(rows[:5]) == ("dq1_deg", "dq2_deg")  # no failure: no contrast


def test_finite_summary_and_outcome_counts():
    assert finite([1, None, math.nan, 2.5]).tolist() == [1.0, 2.5]
    assert summary(np.array([1.0, 2.0, 6.0])) == ["3", "3", "2", "1", "6"]
    rows = [_row(0, True, {}), _row(1, False, {}), _row(1, False, {}, "ibvs")]
    by = {s: [r for r in rows if r["strategy"] == s] for s in ("hold", "ibvs")}
    table = outcomes(rows, by, ["hold", "ibvs"], [])[1]
    assert "<tr><td>hold</td><td>1</td><td>1</td><td>2</td></tr>" in table


def test_basin_bins_have_equal_counts_and_the_table_the_rates():
    rows = [_row(i, i % 4 != 0, {"dq1_deg": float(i)}) for i in range(16)]
    parts = basin({"hold": rows}, ["hold"], bins=4)
    table = parts[-1]
    counts = re.findall(r"<tr><td>hold</td><td>[^<]+</td><td>(\d+)</td><td>(\d+)</td>", table)
    assert [int(n) for n, _ in counts] == [4, 4, 4, 4] and sum(int(k) for _, k in counts) == 12
