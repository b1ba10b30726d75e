"""ebvs_hybrid.hybrid.metrics: one definition of a run's metrics, for single runs and batches.

The batch (``simulate_batch``) computes its metrics vectorised from what its frame loop keeps,
a single run from its arc; both must give the same names and the same values for the same
starts, every mode's time included (issue 19: the batch once dropped OFF_ODOMETRY)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import ebvs_hybrid
from ebvs_hybrid.engines.sampled.batch import simulate_batch
from ebvs_hybrid.engines.sampled.driver import run_sampled
from ebvs_hybrid.hybrid.automaton import Automaton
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
from ebvs_hybrid.hybrid.regions import Crossing
from ebvs_hybrid.hybrid.results import SimulationResult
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


# ------------------------------------------------------------ a hand-built arc, by hand

# The arc, one sample a row: t, j, mode. Jumps at 0.2 (ON → OFF_HOLD), 0.5 (→ ON),
# 0.8 (a crossing without an event, ON stays ON), each with the samples before and after
# at one time (the continuous engine's record), and at 0.95 (→ OFF_PREDICT) with one
# sample a frame (the sampled engine's: the mode of a sample holds until the next one).
ARC = [
    (0.0, 0, "ON"),
    (0.1, 0, "ON"),
    (0.2, 0, "ON"),
    (0.2, 1, "OFF_HOLD"),
    (0.5, 1, "OFF_HOLD"),
    (0.5, 2, "ON"),
    (0.8, 2, "ON"),
    (0.8, 3, "ON"),
    (0.9, 3, "ON"),
    (0.95, 4, "OFF_PREDICT"),
    (1.0, 4, "OFF_PREDICT"),
]
CROSSINGS = [
    Crossing(0.2, 1, 1, "square", "out", True),
    Crossing(0.5, 2, 2, "band", "in", True),
    Crossing(0.8, 3, 3, "square", "in", False),
    Crossing(0.95, 4, 2, "band", "out", True),
]


def hand_built(paper51, outcome="timeout", crossings=CROSSINGS, nan_at=None):
    """The arc of :data:`ARC` as a result of paper-5.1 (its ``s*``, tolerance, image):
    every feature at ``s*`` offset by ``(k, -k)`` px at sample ``k``; feature 4 is 3 px
    from the left border at sample 6."""
    aut = Automaton(paper51, "predict")
    t = np.array([a[0] for a in ARC])
    K, N = len(t), paper51.s_star.shape[1]
    features = np.repeat(paper51.s_star[None], K, axis=0).astype(float)
    features[:, 0] += np.arange(K)[:, None]
    features[:, 1] -= np.arange(K)[:, None]
    features[6, 0, 3] = 3.0
    if nan_at is not None:
        features[nan_at] = np.nan
    return SimulationResult.of_run(
        aut,
        "sampled",
        crossings=list(crossings),
        outcome=outcome,
        t_final=1.0,
        images_processed=7,
        frames=26,
        t=t,
        j=np.array([a[1] for a in ARC]),
        q=np.zeros((K, 7)),
        features=features,
        twist=np.zeros((K, 6)),
        mode=np.array([a[2] for a in ARC]),
        controller_features=features.copy(),
    ), N


def test_the_metrics_of_a_hand_built_arc(paper51):
    r, N = hand_built(paper51)
    m = r.metrics
    assert (m["scenario"], m["strategy"], m["engine"]) == ("paper-5.1", "predict", "sampled")
    assert (m["converged"], m["outcome"], m["t_final"]) == (False, "timeout", 1.0)
    # ON: [0, 0.2] and [0.5, 0.95]; OFF_HOLD: [0.2, 0.5]; OFF_PREDICT: [0.95, 1.0]
    tim = m["time_in_mode"]
    assert set(tim) == {mode.value for mode in Mode}  # every mode, the unvisited ones at 0
    assert tim["ON"] == pytest.approx(0.65) and tim["OFF_HOLD"] == pytest.approx(0.3)
    assert tim["OFF_PREDICT"] == pytest.approx(0.05) and tim["OFF_ODOMETRY"] == 0.0
    assert sum(tim.values()) == pytest.approx(r.t_final)
    assert (m["n_events"], m["n_crossings"], m["mode_switches"], m["off_intervals"]) == (3, 4, 3, 2)
    assert m["events"] == [c.as_dict() for c in CROSSINGS if c.event]
    assert m["min_inter_event_time"] == pytest.approx(0.3)  # 0.2 → 0.5 and 0.5 → 0.95
    assert m["final_error_px"] == 10.0  # the last sample is (10, -10) px off s*
    assert m["min_border_margin_px"] == 3.0
    assert (m["frames"], m["images_processed"]) == (26, 7)


def test_missing_values_one_way(paper51):
    """One event: no inter-event time (NaN); a non-finite sample is left out of the border
    margin; a converged run says so."""
    r, _ = hand_built(paper51, outcome="converged", crossings=CROSSINGS[:1], nan_at=6)
    m = r.metrics
    assert math.isnan(m["min_inter_event_time"]) and m["n_events"] == 1
    assert m["converged"] and m["outcome"] == "converged"
    assert np.isfinite(m["min_border_margin_px"]) and m["min_border_margin_px"] > 3.0
    none, _ = hand_built(paper51, crossings=[])
    assert none.metrics["n_events"] == 0 and math.isnan(none.metrics["min_inter_event_time"])


def by_hand(r) -> dict:
    """The arc's figures by a plain loop over its samples."""
    tim = {m.value: 0.0 for m in Mode}
    switches, off, prev_on = 0, 0, True
    for k in range(len(r.t) - 1):
        tim[r.mode[k]] += r.t[k + 1] - r.t[k]
    for k in range(len(r.t)):
        on = r.mode[k] == "ON"
        if k and r.mode[k] != r.mode[k - 1]:
            switches += 1
        if prev_on and not on:
            off += 1
        prev_on = on
    ev = [c.t for c in r.crossings if c.event]
    gaps = [b - a for a, b in zip(ev, ev[1:])]
    W, H = r.extra["image_size"]
    u, v = r.features[:, 0], r.features[:, 1]
    border = np.nanmin(np.minimum(np.minimum(u, W - u), np.minimum(v, H - v)))
    return {
        "time_in_mode": tim,
        "mode_switches": switches,
        "off_intervals": off,
        "n_events": len(ev),
        "n_crossings": len(r.crossings),
        "min_inter_event_time": min(gaps) if gaps else math.nan,
        "min_border_margin_px": float(border),
        "final_error_px": float(np.max(np.abs(r.features[-1] - r.s_star))),
        "converged": r.outcome == "converged",
    }


@pytest.mark.parametrize("engine", ["sampled", "continuous"])
@pytest.mark.parametrize("strategy", ["hold", "predict"])
def test_the_metrics_of_a_paper_run_are_its_arcs(engine, strategy):
    r = ebvs_hybrid.simulate("paper-5.1", strategy=strategy, engine=engine)
    m, ref = r.metrics, by_hand(r)
    assert ref["n_events"] >= 2 and ref["off_intervals"] >= 1  # the arc has something to count
    for k, x in ref.items():
        if k == "time_in_mode":
            for mode, s in x.items():
                assert m[k][mode] == pytest.approx(s, abs=1e-12), mode
        elif isinstance(x, float):
            assert m[k] == pytest.approx(x, abs=1e-12), k
        else:
            assert m[k] == x, k
