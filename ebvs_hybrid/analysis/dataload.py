"""Data load: the bytes a frame camera sends per strategy, against what an event camera sends.

The seed's conclusion proposes to measure what event-based servoing saves in *data*, not only
in images processed. This module turns one run (:class:`~ebvs_hybrid.hybrid.results.SimulationResult`)
into bytes per channel with a deliberately simple, hand-checkable model.

The model and its assumptions
-----------------------------
**Frame camera** (grayscale, ``W × H`` pixels, ``bytes_per_pixel`` each, 1 by default; no
compression, no protocol overhead): one frame is ``W·H·bytes_per_pixel`` bytes.

What a strategy needs from it (:func:`frame_need`, :func:`frame_camera_bytes`, the one rule;
``ebvs compare`` applies it too):

- Classical IBVS (``ibvs``) needs every frame: ``frames`` (``metrics["frames"]``, one per
  period ``T`` from ``t = 0`` to the end of the run) frames; so does the ``threshold`` rule,
  which checks every frame's features to decide whether to take it.
- ``periodic`` and ``self-triggered`` need only the frames the controller processed
  (``metrics["images_processed"]``): nothing is watched in between.
- Event-based servoing (``hold``, ``predict``, ``odometry``, ``predict-fov``, and a registered
  plug-in) needs the frames the controller processed (the frames taken in ON)
  **plus** the region-crossing messages of the event generator that decides when to take
  them: one message of ``event_bytes`` per crossing (``metrics["n_crossings"]``; every
  crossing, not only those that flip the detector, since the generator reports each).
  Assumption: the camera sends a frame only when asked (a triggered camera), so the
  frames in OFF cost nothing.

**Event camera** (a DVS: it sends one event of ``event_bytes`` — x, y, timestamp,
polarity; 8 bytes by default — whenever a pixel's log-brightness changes by one contrast
step): the scene is four dark circular marks of diameter ``D = mark_diameter_px`` on a
uniform plate and a uniform, static background (no texture, no flicker, no sensor noise
unless ``background_rate_hz`` > 0, in events per pixel per second). A disc moving at image
speed ``|ṡ_i|`` px/s sweeps ``D·|ṡ_i|`` px²/s with its leading edge and as many with its
trailing edge; each swept pixel fires once per contrast level the mark's edge spans
(``contrast_levels``, 1 by default). So mark ``i`` sends ``2·D·|ṡ_i|·contrast_levels``
events per second, and over the run

    events_i = 2 · D · contrast_levels · ∫ |ṡ_i(t)| dt = 2 · D · contrast_levels · L_i,

``L_i`` the length of feature ``i``'s path in the image (from ``result.features`` and
``result.t``: the sum of ``‖s_i(t_{k+1}) - s_i(t_k)‖`` over the samples, exact for the
recorded piecewise-linear path). Further assumptions: ``D`` is constant (the marks' image
size changes little over the run), the marks never overlap, and the event camera watches
during the whole run whatever the strategy (it is what emulates the event generator), so its
load depends on the strategy only through the path the features take. Motion blur,
refractory periods and bandwidth limits are ignored.

Example
-------
>>> import ebvs_hybrid
>>> from ebvs_hybrid.scenario.definition import load_scenario
>>> sc = load_scenario("paper-5.2")
>>> r = ebvs_hybrid.simulate(sc, strategy="ibvs", engine="sampled")
>>> d = data_load(r, sc)
>>> d["frame_bytes"], d["frame_camera_bytes"] == d["frames"] * 640 * 480
(307200, True)
"""

from __future__ import annotations

from enum import Enum

import numpy as np

from ebvs_hybrid.errors import ModelError

__all__ = ["data_load", "image_path_lengths", "frame_need", "frame_camera_bytes", "FrameNeed", "DATA_LOAD_KEYS"]

DATA_LOAD_KEYS = (
    "strategy",
    "frame_bytes",
    "frames",
    "images_processed",
    "n_crossings",
    "frame_camera_all_frames_bytes",
    "frame_camera_processed_bytes",
    "region_event_bytes",
    "frame_camera_bytes",
    "dvs_events",
    "event_camera_bytes",
    "path_length_px",
)


class FrameNeed(str, Enum):
    """What a strategy needs from a frame camera (the module docstring)."""

    EVERY_FRAME = "every_frame"
    PROCESSED = "processed"
    PROCESSED_AND_CROSSINGS = "processed_and_crossings"


_NEEDS = {
    "ibvs": FrameNeed.EVERY_FRAME,
    "threshold": FrameNeed.EVERY_FRAME,  # checks every frame's features
    "periodic": FrameNeed.PROCESSED,
    "self-triggered": FrameNeed.PROCESSED,
}


def frame_need(strategy) -> FrameNeed:
    """What ``strategy`` needs from a frame camera; the paper's region rules and any other
    registered strategy: the processed frames and the region-crossing messages.

    >>> frame_need("ibvs").value, frame_need("periodic").value, frame_need("hold").value
    ('every_frame', 'processed', 'processed_and_crossings')
    """
    return _NEEDS.get(str(getattr(strategy, "value", strategy)), FrameNeed.PROCESSED_AND_CROSSINGS)


def frame_camera_bytes(strategy, frames, images, crossings, frame_bytes, event_bytes=8.0):
    """The bytes ``strategy`` needs from a frame camera over a run of ``frames`` frames,
    ``images`` processed and ``crossings`` region crossings (numbers, or arrays over runs):
    ``frames·frame_bytes``, ``images·frame_bytes`` or ``images·frame_bytes +
    crossings·event_bytes`` as :func:`frame_need` says.

    >>> frame_camera_bytes("hold", 51, 20, 2, 307200)
    6144016.0
    """
    need = frame_need(strategy)
    if need is FrameNeed.EVERY_FRAME:
        return frames * frame_bytes
    if need is FrameNeed.PROCESSED:
        return images * frame_bytes
    return images * frame_bytes + crossings * event_bytes


def image_path_lengths(features: np.ndarray) -> np.ndarray:
    """(N,) length in pixels of each feature's path over the samples ``features`` (K, 2, N);
    steps with a non-finite end (a point behind the camera) are left out."""
    uv = np.asarray(features, dtype=float)
    if uv.ndim != 3 or uv.shape[1] != 2:
        raise ModelError("features", list(uv.shape), "an array of shape (K, 2, N)")
    if uv.shape[0] < 2:
        return np.zeros(uv.shape[2])
    step = np.hypot(*np.diff(uv, axis=0).transpose(1, 0, 2))  # (K-1, N)
    return np.where(np.isfinite(step), step, 0.0).sum(axis=0)


def _positive(name, value, allow_zero=False):
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) and np.isfinite(value)
    ok = ok and (value >= 0 if allow_zero else value > 0)
    if not ok:
        raise ModelError(name, value, "a finite number " + (">= 0" if allow_zero else "> 0"))
    return float(value)


def data_load(
    result,
    scenario=None,
    bytes_per_pixel: float = 1,
    event_bytes: float = 8,
    mark_diameter_px: float = 10.0,
    contrast_levels: float = 1,
    background_rate_hz: float = 0.0,
) -> dict:
    """Bytes per channel of one run (see the module docstring for the model).

    ``scenario`` gives the image size (default: the run's ``extra["image_size"]``). Returns
    a dict with the keys :data:`DATA_LOAD_KEYS`:

    - ``frame_bytes``: one frame, ``W·H·bytes_per_pixel``;
    - ``frame_camera_all_frames_bytes``: every frame (``frames × frame_bytes``);
    - ``frame_camera_processed_bytes``: the processed frames only;
    - ``region_event_bytes``: the region-crossing messages (``n_crossings × event_bytes``);
    - ``frame_camera_bytes``: what this run's strategy needs from a frame camera
      (:func:`frame_camera_bytes`);
    - ``dvs_events`` and ``event_camera_bytes``: what an event camera sends over the run;
    - ``path_length_px``: the features' image path lengths ``L_i``.
    """
    bpp = _positive("bytes_per_pixel", bytes_per_pixel)
    eb = _positive("event_bytes", event_bytes)
    D = _positive("mark_diameter_px", mark_diameter_px)
    levels = _positive("contrast_levels", contrast_levels)
    bg = _positive("background_rate_hz", background_rate_hz, allow_zero=True)
    if scenario is not None:
        W, H = scenario.camera.width, scenario.camera.height
    else:
        W, H = result.extra["image_size"]
    frame = W * H * bpp
    frames, images, crossings = int(result.frames), int(result.images_processed), len(result.crossings)
    all_frames = frames * frame
    processed = images * frame
    region = crossings * eb
    strategy = str(getattr(result.strategy, "value", result.strategy))
    needed = frame_camera_bytes(strategy, frames, images, crossings, frame, eb)
    L = image_path_lengths(result.features)
    duration = float(result.t[-1] - result.t[0]) if len(result.t) else 0.0
    events = 2.0 * D * levels * float(L.sum()) + bg * W * H * duration

    def num(x):
        return int(x) if float(x).is_integer() else float(x)

    out = {
        "strategy": strategy,
        "frame_bytes": num(frame),
        "frames": frames,
        "images_processed": images,
        "n_crossings": crossings,
        "frame_camera_all_frames_bytes": num(all_frames),
        "frame_camera_processed_bytes": num(processed),
        "region_event_bytes": num(region),
        "frame_camera_bytes": num(needed),
        "dvs_events": float(events),
        "event_camera_bytes": float(events * eb),
        "path_length_px": L.tolist(),
    }
    assert tuple(out) == DATA_LOAD_KEYS
    return out
