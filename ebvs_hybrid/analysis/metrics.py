"""Convergence, event and visibility figures of one run (docs/design.md, *Outcomes*).

``compute_metrics(result)`` returns exactly the keys of ``ebvs simulate --json``:
``scenario, strategy, engine, converged, outcome, final_error_px, t_final, n_events, events,
n_crossings, mode_switches, off_intervals, time_in_mode, frames, images_processed,
min_border_margin_px, min_inter_event_time``.
"""

from __future__ import annotations

import numpy as np

from ebvs_hybrid.hybrid.automaton import Mode
from ebvs_hybrid.hybrid.spans import off_spans, on_spans
from ebvs_hybrid.model.geometry import chord_distance

__all__ = [
    "compute_metrics",
    "METRIC_KEYS",
    "time_in_mode",
    "border_margin",
    "off_spans",
    "on_spans",
    "chord_deviations_mm",
]

METRIC_KEYS = (
    "scenario",
    "strategy",
    "engine",
    "converged",
    "outcome",
    "final_error_px",
    "t_final",
    "n_events",
    "events",
    "n_crossings",
    "mode_switches",
    "off_intervals",
    "time_in_mode",
    "frames",
    "images_processed",
    "min_border_margin_px",
    "min_inter_event_time",
)


def time_in_mode(t: np.ndarray, mode: np.ndarray) -> dict:
    """Seconds spent in each mode: each sample's mode holds until the next sample."""
    dt = np.diff(t)
    return {m.value: float(np.sum(dt[mode[:-1] == m.value])) for m in Mode}


def chord_deviations_mm(t: np.ndarray, mode: np.ndarray, centres: np.ndarray) -> list[float]:
    """For each OFF span, the largest distance (mm) of the camera centre ``centres`` (K, 3),
    in metres, from the chord joining its positions at the span's first and last samples.
    0 for a straight blind path (the seed's §5.2 claim); a span of one sample gives 0.

    >>> t = np.arange(3.0); mode = np.array(["OFF_HOLD"] * 3)
    >>> chord_deviations_mm(t, mode, np.array([[0, 0, 0], [0.5, 0.002, 0], [1.0, 0, 0]]))
    [2.0]
    """
    out = []
    for t0, t1, _ in off_spans(t, mode):
        idx = np.flatnonzero((t >= t0) & (t <= t1) & (mode != Mode.ON.value))
        out.append(chord_distance(centres[idx], centres[idx[0]], centres[idx[-1]]) * 1e3)
    return out


def border_margin(result) -> np.ndarray:
    """(K,) smallest distance of any feature to the image border (px) at each sample."""
    W, H = result.extra["image_size"]
    uv = result.features
    return np.minimum.reduce([uv[:, 0].min(1), (W - uv[:, 0]).min(1), uv[:, 1].min(1), (H - uv[:, 1]).min(1)])


def compute_metrics(r) -> dict:
    events = r.events
    ev_t = np.array([e.t for e in events])
    final_err = float(np.max(np.abs(r.features[-1] - r.s_star))) if len(r.t) else float("nan")
    switches = int(np.sum(r.mode[1:] != r.mode[:-1])) if len(r.mode) > 1 else 0
    margin = border_margin(r)
    margin = margin[np.isfinite(margin)]
    m = {
        "scenario": r.scenario,
        "strategy": r.strategy,
        "engine": r.engine,
        "converged": r.outcome == "converged",
        "outcome": r.outcome,
        "final_error_px": final_err,
        "t_final": float(r.t_final),
        "n_events": len(events),
        "events": [e.as_dict() for e in events],
        "n_crossings": len(r.crossings),
        "mode_switches": switches,
        "off_intervals": len(off_spans(r.t, r.mode)),
        "time_in_mode": time_in_mode(r.t, r.mode),
        "frames": int(r.frames),
        "images_processed": int(r.images_processed),
        "min_border_margin_px": float(margin.min()) if margin.size else float("nan"),
        "min_inter_event_time": float(np.min(np.diff(ev_t))) if ev_t.size >= 2 else None,
    }
    assert tuple(m) == METRIC_KEYS
    return m
