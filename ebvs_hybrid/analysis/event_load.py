"""Data load measured: a frame camera, the seed's scheme and the emulated event camera per strategy.

One sampled run per strategy with the event camera in the loop (``[sensor] kind =
"event-camera"``) gives the three channels side by side (bytes):

- ``frame_camera_all_frames_bytes``: a frame camera sending every frame (``W·H`` bytes each);
- ``seed_scheme_bytes``: what the strategy needs from a frame camera
  (:func:`~ebvs_hybrid.analysis.dataload.frame_camera_bytes`: for the region rules the
  frames taken in ON and one 8-byte message per region crossing);
- ``event_camera_bytes``: the emulated stream as written to AEDAT4 (LZ4) by dv-processing
  (:mod:`~ebvs_hybrid.analysis.event_stream`), ``event_camera_events`` its events;

beside the analytic estimate of :func:`~ebvs_hybrid.analysis.dataload.data_load`
(``2·D·levels·L`` events, 8 bytes each) with ``D`` the run's mean disc diameter and
``levels = ⌊|ln(1 − c)|/C⌋`` (:attr:`~ebvs_hybrid.model.sensor.SensorModel.edge_levels`), and
the ratios emulated / analytic (events, bytes).

Example
-------
>>> row = event_load_row("paper-5.2", "ibvs")
>>> row["event_camera_events"] > 0, 0.9 < row["events_ratio"] < 1.0
(True, True)
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ebvs_hybrid.analysis.dataload import data_load
from ebvs_hybrid.analysis.event_stream import event_camera_metrics
from ebvs_hybrid.model.sensor import Sensor
from ebvs_hybrid.scenario.definition import load_scenario

__all__ = ["event_load_row", "event_load_rows", "EVENT_LOAD_KEYS", "with_event_camera"]

EVENT_LOAD_KEYS = (
    "scenario",
    "strategy",
    "outcome",
    "frames",
    "images_processed",
    "n_crossings",
    "frame_camera_all_frames_bytes",
    "seed_scheme_bytes",
    "event_camera_events",
    "event_camera_bytes",
    "analytic_events",
    "analytic_bytes",
    "events_ratio",
    "bytes_ratio",
    "motion_wakes",
)


def with_event_camera(scenario):
    """The scenario with its ``[sensor]`` switched to the event camera."""
    sc = load_scenario(scenario)
    return sc.replace(sensor=dataclasses.replace(sc.sensor, kind=Sensor.EVENT_CAMERA))


def event_load_row(scenario, strategy: str, q0=None, result=None) -> dict:
    """The three channels of one run (``result``: that run, already made with the event camera)."""
    from ebvs_hybrid.engines.api import simulate

    sc = with_event_camera(scenario)
    r = result if result is not None else simulate(sc, strategy=strategy, engine="sampled", q0=q0)
    ec = r.extra["event_camera"]
    D = 2.0 * float(np.nanmean(ec.radius_px))
    est = data_load(r, sc, mark_diameter_px=D, contrast_levels=sc.sensor.edge_levels)
    em = event_camera_metrics(r)
    ratio = lambda a, b: float(a / b) if b else None
    row = {
        "scenario": sc.name,
        "strategy": r.strategy,
        "outcome": r.outcome,
        "frames": est["frames"],
        "images_processed": est["images_processed"],
        "n_crossings": est["n_crossings"],
        "frame_camera_all_frames_bytes": est["frame_camera_all_frames_bytes"],
        "seed_scheme_bytes": est["frame_camera_bytes"],
        "event_camera_events": em["event_camera_events"],
        "event_camera_bytes": em["event_camera_bytes"],
        "analytic_events": est["dvs_events"],
        "analytic_bytes": est["event_camera_bytes"],
        "events_ratio": ratio(em["event_camera_events"], est["dvs_events"]),
        "bytes_ratio": ratio(em["event_camera_bytes"], est["event_camera_bytes"]),
        "motion_wakes": em["motion_wakes"],
    }
    assert tuple(row) == EVENT_LOAD_KEYS
    return row


def event_load_rows(scenario, strategies) -> list[dict]:
    """:func:`event_load_row` for each strategy."""
    return [event_load_row(scenario, s) for s in strategies]
