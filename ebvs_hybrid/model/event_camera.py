"""An emulated event camera: the marks rendered on the plate, events by the contrast threshold.

**Rendering.** Mark ``i`` is a filled disc centred on its projected centre ``s_i`` with
radius ``r_i = fx · (D/2) / Z_i`` (the disc seen face-on at its depth; the marks are small, so
the foreshortening of the plate's tilt is left out). A pixel's area covered by the disc is
taken as ``a = clip(r_i + ½ − ‖p − s_i‖, 0, 1)`` (``p`` the pixel's centre: the area of a unit
pixel cut by a straight edge along its normal, exact for an edge through its centre), the
marks' covers added and clipped to 1; the intensity is ``I = I_plate (1 − c a)``. Only the
windows around the marks are rendered (each mark's bounding box over the frame interval, one
pixel larger); every other pixel sees the uniform plate and never fires.

**Events** (the contrast-threshold model of ESIM, Rebecq et al. 2018, and v2e, Hu et al.
2021). Each pixel keeps a reference log intensity ``L_ref`` (the first image's value). At each
render step ``t_{i-1} → t_i`` a pixel whose ``L = ln I`` moved by ``ΔL = L(t_i) − L_ref``
fires ``n = ⌊|ΔL| / C⌋`` events of polarity ``sign ΔL`` (ON: brighter), the ``m``-th at the
time where ``L`` crosses ``L_ref + m·C·sign ΔL`` on the straight line between the two steps;
then ``L_ref += n·C·sign ΔL``. An event within ``refractory_s`` of the pixel's last one is
dropped (its reference still moves, as v2e's). With ``background_rate_hz`` > 0, noise events
(Poisson in time, uniform over the pixels and polarities, seeded) are added.

Timestamps are integer microseconds, as in AEDAT4.

Example
-------
A disc that moves 3 px to the right in one millisecond fires at its leading (OFF, darker)
and trailing (ON) edges, in equal numbers:

>>> from ebvs_hybrid.model.camera import PinholeCamera
>>> from ebvs_hybrid.model.sensor import SensorModel
>>> cam = PinholeCamera(550.0, 550.0, 320.0, 240.0, 640, 480)
>>> ec = EventCamera(SensorModel(kind="event-camera"), cam, 0.0, np.array([[100.0], [100.0]]), np.array([5.0]))
>>> ev = ec.advance(np.array([0.0, 0.001]), np.array([[[100.0], [100.0]], [[103.0], [100.0]]]), np.full((2, 1), 5.0))
>>> int(ev["polarity"].sum()) == int((~ev["polarity"]).sum()) > 0
True
"""

from __future__ import annotations

import numpy as np

__all__ = ["EventCamera", "EVENT_DTYPE", "disc_cover", "render_log_intensity", "to_event_store"]

EVENT_DTYPE = np.dtype([("timestamp", "<i8"), ("x", "<i2"), ("y", "<i2"), ("polarity", "?")])
_EPS = 1e-9  # against ⌊0.6 / 0.2⌋ = 2 in floating point
PLATE_LOG = 0.0  # ln I_plate: the plate's intensity is the unit


def disc_cover(px, py, centres, radii):
    """The area of pixels ``(px, py)`` ((P,) each, integer coordinates, centres at ``+½``)
    covered by the discs ``centres`` ``(m, 2, N)`` of ``radii`` ``(m, N)`` at ``m`` renders,
    ``a = clip(r + ½ − ‖p − s‖, 0, 1)`` added over the discs: ``(m, P)`` (unclipped).

    >>> disc_cover(np.array([10, 13, 0]), np.array([10, 10, 0]), np.array([[[10.5], [10.5]]]), np.array([[3.0]])).tolist()
    [[1.0, 0.5, 0.0]]
    """
    cx = centres[:, 0, None, :] - (px[None, :, None] + 0.5)  # (m, P, N)
    cy = centres[:, 1, None, :] - (py[None, :, None] + 0.5)
    cover = np.clip(radii[:, None, :] + 0.5 - np.hypot(cx, cy), 0.0, 1.0)
    return np.nan_to_num(cover, nan=0.0).sum(axis=2)  # a mark behind the camera covers nothing


def render_log_intensity(px, py, centres, radii, contrast):
    """``ln I = ln I_plate + ln(1 − c·min(a, 1))`` at pixels ``(px, py)`` for the discs of
    :func:`disc_cover`: ``(m, P)``.

    >>> L = render_log_intensity(np.array([10, 0]), np.array([10, 0]), np.array([[[10.5], [10.5]]]), np.array([[3.0]]), 0.5)
    >>> [round(float(x), 4) for x in L[0]]
    [-0.6931, 0.0]
    """
    return PLATE_LOG + np.log1p(-contrast * np.minimum(disc_cover(px, py, centres, radii), 1.0))


class EventCamera:
    """The pixel array of ``camera`` watching the plate from time ``t0``, the marks then at
    ``uv0`` ``(2, N)`` with radii ``r0`` ``(N,)`` px; :meth:`advance` renders the next
    steps and returns their events (a structured array of :data:`EVENT_DTYPE`)."""

    def __init__(self, model, camera, t0: float, uv0: np.ndarray, r0: np.ndarray):
        self.model = model
        self.W, self.H = int(camera.width), int(camera.height)
        self.ref = np.full(self.W * self.H, PLATE_LOG)  # L_ref per pixel, row-major (y, x)
        self.last = np.full(self.W * self.H, -np.inf)  # the time of each pixel's last event, s
        self.rng = np.random.default_rng([model.noise_seed, 0x45564341])  # "EVCA"
        self.t = float(t0)
        idx, L = self.render(np.asarray(uv0, dtype=float)[None], np.asarray(r0, dtype=float)[None])
        self.ref[idx] = L[0]
        self.count = 0

    def _windows(self, centres, radii) -> list[tuple[int, np.ndarray]]:
        """Each mark's window over the renders (``centres`` ``(m, 2, N)``, ``radii``
        ``(m, N)``): ``(i, linear pixel indices)``, the marks in view only."""
        out = []
        for i in range(centres.shape[2]):
            u, v, r = centres[:, 0, i], centres[:, 1, i], radii[:, i]
            ok = np.isfinite(u) & np.isfinite(v) & np.isfinite(r)
            if not ok.any():
                continue
            x0 = max(int(np.floor(np.min(u[ok] - r[ok]))) - 1, 0)
            x1 = min(int(np.ceil(np.max(u[ok] + r[ok]))) + 1, self.W - 1)
            y0 = max(int(np.floor(np.min(v[ok] - r[ok]))) - 1, 0)
            y1 = min(int(np.ceil(np.max(v[ok] + r[ok]))) + 1, self.H - 1)
            if x1 < x0 or y1 < y0:
                continue
            ys, xs = np.mgrid[y0 : y1 + 1, x0 : x1 + 1]
            out.append((i, (ys * self.W + xs).ravel()))
        return out

    def render(self, centres, radii):
        """``(idx, L)``: the pixels of the marks' windows (linear indices, unique) and their
        ``ln I`` at the renders ``(m, P)``; each window drawn with its own mark, the covers
        of overlapping windows added (:func:`render_log_intensity`, per mark)."""
        wins = self._windows(centres, radii)
        if not wins:
            return np.zeros(0, np.int64), np.zeros((centres.shape[0], 0))
        idx = np.unique(np.concatenate([w for _, w in wins]))
        cover = np.zeros((centres.shape[0], idx.size))
        for i, w in wins:
            cover[:, np.searchsorted(idx, w)] += disc_cover(
                w % self.W, w // self.W, centres[:, :, i : i + 1], radii[:, i : i + 1]
            )
        a = np.minimum(cover, 1.0)
        return idx, PLATE_LOG + np.log1p(-self.model.mark_contrast * a)

    def advance(self, times: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """The events of the renders at ``times`` ``(m,)`` (``times[0]`` the last render,
        ``centres`` ``(m, 2, N)`` and ``radii`` ``(m, N)`` there), in time order."""
        model = self.model
        idx, L = self.render(centres, radii)  # (P,), (m, P)
        chunks = [self._step(idx, L[i - 1], L[i], times[i - 1], times[i]) for i in range(1, len(times))]
        if model.background_rate_hz > 0:
            chunks.append(self._noise(times[0], times[-1]))
        self.t = float(times[-1])
        ev = np.concatenate(chunks) if chunks else np.zeros(0, EVENT_DTYPE)
        ev = ev[np.argsort(ev["timestamp"], kind="stable")]
        self.count += len(ev)
        return ev

    def _step(self, idx, Lp, Ln, ta, tb) -> np.ndarray:
        """One render step's events at the pixels ``idx`` (``L`` from ``Lp`` to ``Ln``)."""
        C, refr = self.model.contrast_threshold, self.model.refractory_s
        ref = self.ref[idx]
        dL = Ln - ref
        n = np.floor(np.abs(dL) / C + _EPS).astype(np.int64)
        hot = np.flatnonzero(n)
        if hot.size == 0:
            return np.zeros(0, EVENT_DTYPE)
        sign = np.sign(dL[hot])
        pix, n_hot, r_hot = idx[hot], n[hot], ref[hot]
        slope = Ln[hot] - Lp[hot]
        self.ref[pix] = r_hot + sign * n_hot * C
        out = []
        last = self.last[pix]
        for m in range(1, int(n_hot.max()) + 1):
            sel = np.flatnonzero(n_hot >= m)
            level = r_hot[sel] + sign[sel] * m * C
            with np.errstate(divide="ignore", invalid="ignore"):
                frac = np.where(slope[sel] != 0, (level - Lp[hot][sel]) / slope[sel], 1.0)
            t = ta + np.clip(frac, 0.0, 1.0) * (tb - ta)
            keep = t - last[sel] >= refr if refr > 0 else np.ones(sel.size, bool)
            last[sel[keep]] = t[keep]
            e = np.empty(int(keep.sum()), EVENT_DTYPE)
            p = pix[sel[keep]]
            e["timestamp"] = np.round(t[keep] * 1e6).astype(np.int64)
            e["x"], e["y"], e["polarity"] = p % self.W, p // self.W, sign[sel[keep]] > 0
            out.append(e)
        self.last[pix] = last
        return np.concatenate(out)

    def _noise(self, ta, tb) -> np.ndarray:
        """Background events over ``(ta, tb]``: Poisson with ``background_rate_hz`` per pixel."""
        lam = self.model.background_rate_hz * self.W * self.H * (tb - ta)
        k = int(self.rng.poisson(lam))
        e = np.empty(k, EVENT_DTYPE)
        e["timestamp"] = np.round((ta + (tb - ta) * self.rng.random(k)) * 1e6).astype(np.int64)
        e["x"] = self.rng.integers(0, self.W, k)
        e["y"] = self.rng.integers(0, self.H, k)
        e["polarity"] = self.rng.random(k) < 0.5
        return e


def to_event_store(events: np.ndarray):
    """The events (:data:`EVENT_DTYPE`, time-ordered) as a dv-processing ``EventStore``."""
    import dv_processing as dv

    store = dv.EventStore()
    push = store.push_back
    for t, x, y, p in zip(
        events["timestamp"].tolist(), events["x"].tolist(), events["y"].tolist(), events["polarity"].tolist()
    ):
        push(t, x, y, p)
    return store
