"""The metrics of a run, defined once: their names and order, how each is computed from the
run's arc, and their table over a batch (docs/design.md, *Outcomes*).

``compute_metrics(result)`` returns exactly :data:`METRIC_KEYS`, the keys of ``ebvs simulate
--json``: ``scenario, strategy, engine, converged, outcome, final_error_px, t_final, n_events,
events, n_crossings, mode_switches, off_intervals, time_in_mode, frames, images_processed,
min_border_margin_px, min_inter_event_time, max_joint_rate_ratio, saturated_time_s``. ``time_in_mode`` has every :class:`Mode`.

A batch keeps the same metrics as a table (:data:`METRIC_NAMES`): one array of length N per
metric, the run's names and event list left out and ``time_in_mode`` one column per mode
(``time_in_mode_ON`` ... ``time_in_mode_OFF_ODOMETRY``, from the :class:`Mode` enum);
:func:`metric_row` turns a run's metrics into that table's row. A value that does not exist
is NaN for a float (``min_inter_event_time`` of a run with fewer than two events, the border
margin of a run with no finite sample); a start the scenario rejects (outcome
:data:`INVALID_START`, nothing simulated) has its counts -1 and its floats NaN
(:func:`empty_metrics`).

>>> METRIC_NAMES[8:12]
('time_in_mode_ON', 'time_in_mode_OFF_HOLD', 'time_in_mode_OFF_PREDICT', 'time_in_mode_OFF_ODOMETRY')
>>> empty_metrics(2)["outcome"].tolist(), empty_metrics(2)["frames"].tolist()
(['invalid_start', 'invalid_start'], [-1, -1])
"""

from __future__ import annotations

import numpy as np

from ebvs_hybrid.hybrid.modes import Mode
from ebvs_hybrid.hybrid.spans import off_spans, on_spans
from ebvs_hybrid.model.geometry import chord_distance

__all__ = [
    "compute_metrics",
    "metric_row",
    "empty_metrics",
    "mode_time_key",
    "METRIC_KEYS",
    "METRIC_KINDS",
    "METRIC_NAMES",
    "INT_METRICS",
    "INVALID_START",
    "time_in_mode",
    "border_margin",
    "command_ratios",
    "rate_metrics",
    "off_spans",
    "on_spans",
    "chord_deviations_mm",
]

INVALID_START = "invalid_start"

# Each metric and its kind, in the order of ``ebvs simulate --json``: "name" (a run's labels,
# not in the batch table), "events" (the event list), "modes" (a dict over Mode, one table
# column per mode), and the table's dtypes bool, str, int, float.
METRIC_KINDS = {
    "scenario": "name",
    "strategy": "name",
    "engine": "name",
    "converged": "bool",
    "outcome": "str",
    "final_error_px": "float",
    "t_final": "float",
    "n_events": "int",
    "events": "events",
    "n_crossings": "int",
    "mode_switches": "int",
    "off_intervals": "int",
    "time_in_mode": "modes",
    "frames": "int",
    "images_processed": "int",
    "min_border_margin_px": "float",
    "min_inter_event_time": "float",
    "max_joint_rate_ratio": "float",
    "saturated_time_s": "float",
}
METRIC_KEYS = tuple(METRIC_KINDS)


def mode_time_key(mode: Mode) -> str:
    """The table column of the time spent in ``mode``: ``time_in_mode_<name>``."""
    return "time_in_mode_" + Mode(mode).value


def _columns(key: str) -> tuple[str, ...]:
    kind = METRIC_KINDS[key]
    if kind in ("name", "events"):
        return ()
    return tuple(mode_time_key(m) for m in Mode) if kind == "modes" else (key,)


METRIC_NAMES = tuple(c for k in METRIC_KEYS for c in _columns(k))
INT_METRICS = tuple(k for k, kind in METRIC_KINDS.items() if kind == "int")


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


def command_ratios(result) -> np.ndarray:
    """(K,) the rate ratio of the command at each sample: the engine's own record (both
    engines keep what their backend computed: the frame or flow kernel's ``ratio``, the
    reference's ``Plant.rate_ratio``), else, for an arc built by hand, from the samples' joints
    and twists (NaN where the state or the twist is not finite, or the result carries no plant)."""
    if getattr(result, "rate_ratio", None) is not None:
        return result.rate_ratio
    plant = result.extra.get("plant")
    out = np.full(len(result.t), np.nan)
    if plant is None or plant.robot.qd_max is None:
        return out
    for k, (q, v) in enumerate(zip(result.q, result.twist)):
        if np.all(np.isfinite(q)) and np.all(np.isfinite(v)):
            out[k] = plant.rate_ratio(q, v)
    return out


def border_margin(result) -> np.ndarray:
    """(K,) smallest distance of any feature to the image border (px) at each sample."""
    W, H = result.extra["image_size"]
    uv = result.features
    return np.minimum.reduce([uv[:, 0].min(1), (W - uv[:, 0]).min(1), uv[:, 1].min(1), (H - uv[:, 1]).min(1)])


def rate_metrics(t: np.ndarray, ratio: np.ndarray) -> tuple[float, float]:
    """``(max_joint_rate_ratio, saturated_time_s)`` from the command's rate ratio at each
    sample (:meth:`~ebvs_hybrid.servo.plant.Plant.rate_ratio`, ``maxᵢ |q̇_c,i| / q̇_max,i``):
    over the samples whose command acted (every sample but the last, each holding until the
    next), the largest ratio and the time it was above 1 (the command beyond the speed limits,
    saturated when the actuators have them). NaN, NaN without limits data.

    >>> rate_metrics(np.array([0.0, 0.5, 1.0, 1.5]), np.array([0.5, 1.4, 2.0, 9.0]))
    (2.0, 1.0)
    """
    r, dt = np.asarray(ratio, dtype=float)[:-1], np.diff(t)
    if r.size == 0 or np.all(np.isnan(r)):
        return float("nan"), float("nan")
    return float(np.nanmax(r)), float(np.sum(dt[r > 1.0]))


def compute_metrics(r) -> dict:
    """The metrics of run ``r`` (a :class:`~ebvs_hybrid.hybrid.results.SimulationResult`),
    keys :data:`METRIC_KEYS`: the largest pixel error of the last sample, the crossings and
    events, the mode switches between samples, the OFF spans, the time in each mode, the
    smallest border margin over the finite samples and the shortest time between two events."""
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
        "min_inter_event_time": float(np.min(np.diff(ev_t))) if ev_t.size >= 2 else float("nan"),
    }
    m["max_joint_rate_ratio"], m["saturated_time_s"] = rate_metrics(r.t, command_ratios(r))
    assert tuple(m) == METRIC_KEYS
    return m


def metric_row(m: dict) -> dict:
    """A run's metrics ``m`` (:func:`compute_metrics`) as a row of the batch table, keys
    :data:`METRIC_NAMES` (``time_in_mode`` one value per mode)."""
    row = {}
    for key in METRIC_KEYS:
        if METRIC_KINDS[key] == "modes":
            row.update({mode_time_key(mode): m[key][mode.value] for mode in Mode})
        elif _columns(key):
            row[key] = m[key]
    return row


def empty_metrics(N: int) -> dict:
    """The batch table of ``N`` rejected starts: outcome :data:`INVALID_START`, not
    converged, counts -1, floats NaN; the runs that are simulated then fill their rows."""
    kinds = {c: ("float" if METRIC_KINDS.get(c) is None else METRIC_KINDS[c]) for c in METRIC_NAMES}
    fill = {
        "bool": lambda: np.zeros(N, bool),
        "str": lambda: np.full(N, INVALID_START, dtype=object),
        "int": lambda: np.full(N, -1, dtype=np.int64),
        "float": lambda: np.full(N, np.nan),
    }
    return {c: fill[kind]() for c, kind in kinds.items()}
