"""ebvs_hybrid.report.paper_tables: the paper page's tables from real runs."""

import re

import pytest

import ebvs_hybrid
from ebvs_hybrid.hybrid.metrics import off_spans
from ebvs_hybrid.report.paper_tables import (
    COMPARISON_HEAD,
    SHOWN_SPANS,
    comparison_table,
    off_list,
    rate_cell,
    results_table,
    sweep_table,
)
from ebvs_hybrid.scenario.definition import load_scenario


@pytest.fixture(scope="module")
def runs():
    sc = load_scenario("paper-5.1")
    return sc, {s: ebvs_hybrid.simulate(sc, strategy=s, engine="sampled") for s in ("ibvs", "hold")}


def _cells(table, klass):
    row = re.search(rf'<tr class="{klass}">(.*?)</tr>', table, re.S).group(1)
    return re.findall(r"<td>(.*?)</td>", row, re.S)


def test_results_table_states_each_runs_events_and_off_spans(runs):
    _, rs = runs
    t = results_table(rs)
    hold = _cells(t, "strategy-hold")
    m = rs["hold"].metrics
    assert hold[2] == str(m["n_events"]) == str(len(rs["hold"].events))
    assert hold[3].count("<br>") == m["n_events"] - 1 and hold[3].startswith("E1: t=")
    assert hold[4].split("<br>")[0] == str(len(off_spans(rs["hold"].t, rs["hold"].mode))) == str(m["off_intervals"])
    assert (
        _cells(t, "strategy-ibvs")[3] == "E1: t=0.120 s, feature 4, band, out<br>E2: t=0.280 s, feature 3, square, in"
    )
    assert off_list(rs["ibvs"]) == "0"


def test_a_long_off_list_shows_its_first_spans_and_the_total(runs):
    sc, _ = runs
    r = ebvs_hybrid.simulate(sc, strategy="self-triggered", engine="sampled")
    spans = off_spans(r.t, r.mode)
    assert len(spans) > SHOWN_SPANS
    lines = off_list(r).split("<br>")
    assert lines[0] == str(len(spans)) and len(lines) == SHOWN_SPANS + 2
    total = sum(b - a for a, b, _ in spans)
    assert lines[-1] == f"… and {len(spans) - SHOWN_SPANS} more ({total:.2f} s OFF in all)"


def test_comparison_table_has_every_column(runs):
    sc, rs = runs
    t = comparison_table(rs, sc)
    assert len(_cells(t, "strategy-hold")) == len(COMPARISON_HEAD)
    assert _cells(t, "strategy-ibvs")[8] == "—"  # ibvs never predicts


def test_rate_cell_and_sweep_table():
    assert rate_cell(0, 0) == "—" and rate_cell(10, 10).startswith("10/10 (100 %, 95 % CI 72–100 %)")
    row = dict(strategy="hold", outcome="converged", converged=True, n_events=2, off_intervals=1)
    row.update(images_processed=40, t_converge=2.0, final_error_px=0.4, min_border_margin_px=5.0)
    bad = dict(row, outcome="invalid_start", converged=False)
    cells = _cells(sweep_table([row, bad], ["hold"], "invalid_start"), "strategy-hold")
    assert cells[1].startswith("1/1 ") and cells[2] == "1" and cells[3] == "none"
