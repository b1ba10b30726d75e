"""A run's metrics (``SimulationResult.metrics``, the keys of ``ebvs simulate --json``).

On a small hybrid arc built by hand every figure is worked out here by hand; on the paper
runs of both engines they are recomputed from the arc by a plain loop. (The metrics are
read through ``SimulationResult.metrics``, the one public way to them, whatever module
computes them.)
"""

from __future__ import annotations

import numpy as np
import pytest

import ebvs_hybrid
from ebvs_hybrid.hybrid.automaton import Automaton
from ebvs_hybrid.hybrid.modes import Mode
from ebvs_hybrid.hybrid.regions import Crossing
from ebvs_hybrid.hybrid.results import SimulationResult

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
    """One event: no inter-event time (None); a non-finite sample is left out of the border
    margin; a converged run says so."""
    r, _ = hand_built(paper51, outcome="converged", crossings=CROSSINGS[:1], nan_at=6)
    m = r.metrics
    assert m["min_inter_event_time"] is None and m["n_events"] == 1
    assert m["converged"] and m["outcome"] == "converged"
    assert np.isfinite(m["min_border_margin_px"]) and m["min_border_margin_px"] > 3.0
    none, _ = hand_built(paper51, crossings=[])
    assert none.metrics["n_events"] == 0 and none.metrics["min_inter_event_time"] is None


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
        "min_inter_event_time": min(gaps) if gaps else None,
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
