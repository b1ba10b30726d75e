"""ebvs_hybrid.hybrid.metrics: one definition of a run's metrics, for single runs and batches.

The batch (``simulate_batch``) computes its metrics vectorised from what its frame loop keeps,
a single run from its arc; both must give the same names and the same values for the same
starts, every mode's time included (issue 19: the batch once dropped OFF_ODOMETRY)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ebvs_hybrid.engines.sampled.batch import simulate_batch
from ebvs_hybrid.engines.sampled.driver import run_sampled
from ebvs_hybrid.hybrid.metrics import (
    INT_METRICS,
    INVALID_START,
    METRIC_KEYS,
    METRIC_NAMES,
    empty_metrics,
    metric_row,
    mode_time_key,
)
from ebvs_hybrid.hybrid.modes import Mode
from ebvs_hybrid.scenario.definition import load_scenario
from ebvs_hybrid.scenario.perturbation import draw_perturbations

STRATEGIES = ("ibvs", "hold", "predict", "odometry")


def same(a, b) -> bool:
    """Equal values, NaN equal to NaN (the one way a missing float is written)."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


def plain(x):
    return x.item() if hasattr(x, "item") else x


def test_the_table_has_every_mode_and_every_metric_but_the_labels():
    assert [mode_time_key(m) for m in Mode] == [c for c in METRIC_NAMES if c.startswith("time_in_mode_")]
    assert "time_in_mode_OFF_ODOMETRY" in METRIC_NAMES
    labels = {"scenario", "strategy", "engine", "events", "time_in_mode"}
    assert [c for c in METRIC_NAMES if not c.startswith("time_in_mode_")] == [k for k in METRIC_KEYS if k not in labels]


def test_an_empty_table_is_invalid_starts_with_counts_minus_one_and_floats_nan():
    m = empty_metrics(3)
    assert tuple(m) == METRIC_NAMES
    for k, v in m.items():
        assert len(v) == 3
        if k in INT_METRICS:
            assert v.tolist() == [-1] * 3
        elif k == "outcome":
            assert v.tolist() == [INVALID_START] * 3
        elif k == "converged":
            assert v.tolist() == [False] * 3
        else:
            assert np.isnan(v).all(), k


@pytest.mark.parametrize("strategy", STRATEGIES)
@pytest.mark.parametrize("name", ["paper-5.1", "paper-5.2"])
def test_single_run_and_batch_metrics_are_one_definition(name, strategy):
    """For the scenario's own start and three drawn ones: the batch's columns are exactly the
    single run's metrics as a table row (same names in the same order, equal values, NaN for
    a missing float in both), and the time in the modes adds up to the run's duration (no
    mode is left out by either)."""
    sc = load_scenario(name)
    drawn = simulate_batch(sc, n=3, seed=0, strategy=strategy)
    b = simulate_batch(sc, q0=np.vstack([sc.q0, drawn.q0]), strategy=strategy)
    for k in METRIC_NAMES:  # the drawn batch is the same runs
        assert all(same(plain(x), plain(y)) for x, y in zip(b.metrics[k][1:], drawn.metrics[k])), k
    assert tuple(b.metrics) == METRIC_NAMES
    assert b.valid.all()
    for i, q0 in enumerate(b.q0):
        m = run_sampled(sc.replace(q0=q0), strategy).metrics
        assert tuple(m) == METRIC_KEYS
        row = metric_row(m)
        assert tuple(row) == METRIC_NAMES
        for k in METRIC_NAMES:
            assert same(plain(b.metrics[k][i]), row[k]), (name, strategy, i, k, b.metrics[k][i], row[k])
        assert sum(m["time_in_mode"].values()) == pytest.approx(m["t_final"], abs=1e-12)
        assert set(m["time_in_mode"]) == {mode.value for mode in Mode}


def test_odometry_spends_time_in_its_mode_in_both():
    """The issue's figure: the paper-5.1 odometry run spends 0.16 s in OFF_ODOMETRY."""
    sc = load_scenario("paper-5.1")
    m = run_sampled(sc, "odometry").metrics
    b = simulate_batch(sc, q0=sc.q0[None], strategy="odometry")
    assert m["time_in_mode"]["OFF_ODOMETRY"] == pytest.approx(0.16, abs=1e-12)
    assert b.metrics["time_in_mode_OFF_ODOMETRY"][0] == m["time_in_mode"]["OFF_ODOMETRY"]


def test_a_missing_inter_event_time_is_nan_in_both():
    """Runs with fewer than two events have no inter-event time: NaN in both, not None in one."""
    sc = load_scenario("paper-5.1")
    q0s = sc.q0[None] + np.radians(draw_perturbations(sc, 10, 0, 0.5))
    b = simulate_batch(sc, q0=q0s, strategy="ibvs")
    few = [i for i in np.flatnonzero(b.valid) if b.metrics["n_events"][i] < 2]
    assert len(few) >= 2  # the draws hold runs with 0 and 1 events
    for i in few:
        m = run_sampled(sc.replace(q0=q0s[i]), "ibvs").metrics
        assert m["n_events"] == b.metrics["n_events"][i]
        assert isinstance(m["min_inter_event_time"], float) and math.isnan(m["min_inter_event_time"])
        assert math.isnan(b.metrics["min_inter_event_time"][i])
