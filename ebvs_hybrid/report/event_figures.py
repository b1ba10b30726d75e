"""Figures of the emulated event camera's stream (a sampled run with ``[sensor] kind = "event-camera"``).

- :func:`accumulated_events`: the events of a time window drawn as an image, ON (brighter)
  events red, OFF (darker) blue, the true features at the window's end and ``s*``;
- :func:`event_rate`: events per second over the run (one bar per frame interval), the ON
  and OFF spans shaded, the events of the automaton (region and motion) marked.

Both return a :class:`matplotlib.figure.Figure` built without ``pyplot``; artists tests look
for carry a ``gid`` (``"on-span"``, ``"off-span"``, ``"event-line"``, ``"accumulated"``).

Example
-------
>>> import ebvs_hybrid
>>> from ebvs_hybrid.analysis.event_load import with_event_camera
>>> r = ebvs_hybrid.simulate(with_event_camera("paper-5.2"), strategy="predict", engine="sampled")
>>> len(event_rate(r).axes), len(accumulated_events(r, 0.0, 0.2).axes)
(1, 1)
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ebvs_hybrid.hybrid.metrics import off_spans, on_spans

__all__ = ["accumulated_events", "event_rate", "figure_window"]

ON_COLOR, OFF_COLOR = "tab:green", "tab:red"


def _sensor(result):
    ec = result.extra.get("event_camera")
    if ec is None:
        raise ValueError("the run has no event camera ([sensor] kind = 'event-camera', sampled engine)")
    return ec


def accumulated_events(result, t0: float, t1: float) -> Figure:
    """The events with ``t0 ≤ t < t1`` (s) as an image: per pixel the ON count in red, the
    OFF count in blue (both: purple), zoomed on the events (and the features)."""
    ec = _sensor(result)
    ev = ec.events()
    W, H = result.extra["image_size"]
    sel = (ev["timestamp"] >= round(t0 * 1e6)) & (ev["timestamp"] < round(t1 * 1e6))
    x, y, p = ev["x"][sel].astype(int), ev["y"][sel].astype(int), ev["polarity"][sel]
    on, off = np.zeros((H, W)), np.zeros((H, W))
    np.add.at(on, (y[p], x[p]), 1.0)
    np.add.at(off, (y[~p], x[~p]), 1.0)
    top = max(float(on.max()), float(off.max()), 1.0)
    a_on, a_off = on / top, off / top
    img = np.stack([1 - a_off, 1 - np.maximum(a_on, a_off), 1 - a_on], axis=2)
    fig = Figure(figsize=(12.5, 8.0))  # as wide as the report's other figures
    ax = fig.add_subplot()
    ax.imshow(img, interpolation="nearest", gid="accumulated")
    k = max(int(np.searchsorted(result.t, t1, side="right")) - 1, 0)  # the last frame by t1
    ax.plot(*result.features[k], "k+", ms=12, label=f"true features at {result.t[k]:.2f} s")
    ax.plot(*result.s_star, "gx", ms=8, label="s*")
    us = np.concatenate([x + 0.5, result.features[k][0], result.s_star[0]])
    vs = np.concatenate([y + 0.5, result.features[k][1], result.s_star[1]])
    ax.set(
        xlim=(max(float(np.nanmin(us)) - 20, 0), min(float(np.nanmax(us)) + 20, W)),
        ylim=(min(float(np.nanmax(vs)) + 20, H), max(float(np.nanmin(vs)) - 20, 0)),
        xlabel="u [px]",
        ylabel="v [px]",
        title=f"{result.scenario} / {result.strategy}: {int(sel.sum())} events in [{t0:g}, {t1:g}) s "
        f"(ON red, OFF blue; darkest {top:g} per pixel)",
    )
    ax.legend(loc="lower right", fontsize="small")
    return fig


def figure_window(result) -> tuple[float, float]:
    """The accumulated image's default window: the first OFF span, else the first 0.2 s."""
    spans = off_spans(result.t, result.mode)
    if spans:
        return spans[0][0], spans[0][1]
    return float(result.t[0]), float(result.t[0]) + 0.2


def event_rate(result) -> Figure:
    """Events per second over the run, per frame interval, with the ON/OFF spans shaded."""
    ec = _sensor(result)
    t = np.asarray(ec.frame_t)
    n = np.asarray(ec.frame_events, dtype=float)
    fig = Figure(figsize=(12.5, 4.0))
    ax = fig.add_subplot()
    for a, b, _ in on_spans(result.t, result.mode):
        ax.axvspan(a, b, color=ON_COLOR, alpha=0.12, lw=0, gid="on-span")
    for a, b, _ in off_spans(result.t, result.mode):
        ax.axvspan(a, b, color=OFF_COLOR, alpha=0.18, lw=0, gid="off-span")
    if len(t) > 1:
        dt = np.diff(t)
        ax.bar(t[:-1], n[1:] / dt, width=dt, align="edge", color="0.3", label="events / s")
    for c in result.events:
        ax.axvline(c.t, color="k", ls="--", lw=0.8, gid="event-line")
        ax.text(c.t, 1.0, f" {c.region}", transform=ax.get_xaxis_transform(), fontsize="x-small", va="top")
    ax.set(
        xlabel="t [s]",
        ylabel="events per second",
        title=f"{result.scenario} / {result.strategy}: {ec.events_count} events (ON green, OFF red)",
    )
    ax.legend(loc="upper right", fontsize="small")
    return fig
