"""The event camera's stream of a run, encoded: an AEDAT4 file written by dv-processing.

The events of a sampled run with ``[sensor] kind = "event-camera"`` (the run's
``extra["event_camera"]``, :class:`~ebvs_hybrid.engines.sampled.event_sensor.EventSensorLoop`)
go into a dv-processing ``EventStore`` and out through ``dv.io.MonoCameraWriter`` with an
event-only configuration and LZ4 compression (the format and compression of iniVation's
DV software): ``event_camera_bytes`` is that file's size, packet headers, timestamps
and compression included (not 8 bytes an event).

Example
-------
>>> import tempfile, os
>>> from ebvs_hybrid.model.event_camera import EVENT_DTYPE
>>> ev = np.zeros(3, EVENT_DTYPE); ev["timestamp"] = [1, 2, 3]; ev["x"] = [1, 2, 3]
>>> path = os.path.join(tempfile.mkdtemp(), "events.aedat4")
>>> n = write_events(path, ev, (640, 480))
>>> n == os.path.getsize(path), count_events(path)
(True, 3)
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from ebvs_hybrid.model.event_camera import to_event_store

__all__ = ["write_events", "count_events", "read_events", "encoded_bytes", "event_camera_metrics", "CAMERA_NAME"]

CAMERA_NAME = "ebvs-emulated-dvs"


def write_events(path, events: np.ndarray, size: tuple[int, int]) -> int:
    """Write ``events`` (time-ordered, :data:`~ebvs_hybrid.model.event_camera.EVENT_DTYPE`)
    to the AEDAT4 file ``path`` (LZ4) for a sensor of ``size`` ``(W, H)``; its size in bytes."""
    import dv_processing as dv

    config = dv.io.MonoCameraWriter.EventOnlyConfig(CAMERA_NAME, (int(size[0]), int(size[1])), dv.CompressionType.LZ4)
    writer = dv.io.MonoCameraWriter(str(path), config)
    if len(events):
        writer.writeEvents(to_event_store(events))
    del writer  # the file is complete when the writer closes
    return os.path.getsize(path)


def read_events(path) -> np.ndarray:
    """Every event of an AEDAT4 file, read back by ``dv.io.MonoCameraRecording``."""
    import dv_processing as dv

    rec = dv.io.MonoCameraRecording(str(path))
    parts = []
    while rec.isRunning():
        batch = rec.getNextEventBatch()
        if batch is None:
            break
        parts.append(batch.numpy())
    return np.concatenate(parts) if parts else np.zeros(0)


def count_events(path) -> int:
    """How many events an AEDAT4 file holds (:func:`read_events`)."""
    return int(len(read_events(path)))


def encoded_bytes(events: np.ndarray, size: tuple[int, int]) -> int:
    """The encoded stream's size: :func:`write_events` into a scratch file."""
    with tempfile.TemporaryDirectory(prefix="ebvs-events-") as d:
        return write_events(Path(d) / "events.aedat4", events, size)


def event_camera_metrics(result, path=None) -> dict:
    """The event camera's figures of a run (``{}`` for a frame camera): ``event_camera_events``,
    ``event_camera_bytes`` (the AEDAT4 file's size; the file written at ``path`` when given),
    ``tracker_error_px`` (max and RMS) and ``motion_wakes``."""
    sensor = result.extra.get("event_camera")
    if sensor is None:
        return {}
    ev = sensor.events()
    size = result.extra["image_size"]
    n_bytes = encoded_bytes(ev, size) if path is None else write_events(path, ev, size)
    s = sensor.summary()
    return {"event_camera_events": s["event_camera_events"], "event_camera_bytes": int(n_bytes), **s}
