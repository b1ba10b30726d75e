"""Features from events: each mark's image position kept from the events near it.

Started from the first image's features. At the end ``t`` of each frame interval the recent
events (at most ``horizon_s`` old) within ``r_i + margin`` px of mark ``i``'s track (``r_i``
its disc radius; the track extrapolated from the last position with the last velocity,
the first reach grown by the distance it moved in the interval and ``search_px``; the first
selection also takes the interval's events within twice that distance of the last position,
so that a reversed motion, the command's jump at a switch, is not lost; an event is only
ever taken by the mark whose last position is nearest) are fitted by a straight line in time,

    e_x = a_x + b_x (t_e − t),    e_y = a_y + b_y (t_e − t)      (least squares),

so that ``(a_x, a_y)`` is the mark's position at ``t`` and ``b`` its velocity: a disc's
leading edge (OFF events) and trailing edge (ON events) lie on either side of its centre and
their offsets cancel, and the fit removes the lag a plain mean of the events would have (half
the window times the speed). The fit takes the interval's events, or the latest
``n_events`` when the interval has fewer (a slow mark fires few events a frame); the
selection along the fitted track and the fit are repeated four times (a mean shift). A mark
with fewer than ``min_new`` events in the interval (or fewer than 12 to fit) has not
moved: its position is kept.

Example
-------
>>> tr = MarkTracker(np.array([[10.0], [20.0]]), np.array([3.0]))
>>> ev = np.zeros(2, dtype=[("timestamp", "<i8"), ("x", "<i2"), ("y", "<i2"), ("polarity", "?")])
>>> tr.update(ev, 0.04, np.array([3.0])).tolist()  # too few events: kept
[[10.0], [20.0]]
"""

from __future__ import annotations

import numpy as np

__all__ = ["MarkTracker"]

MIN_FIT = 12  # events a line fit needs (fewer: the position is kept)


class MarkTracker:
    """The marks' positions ``uv`` ``(2, N)`` px, updated from each interval's events."""

    def __init__(
        self,
        uv0: np.ndarray,
        radii: np.ndarray,
        margin_px: float = 3.0,
        n_events: int = 200,
        min_new: int = 10,
        horizon_s: float = 0.3,
        search_px: float = 10.0,
        t0: float = 0.0,
    ):
        self.uv = np.array(uv0, dtype=float)
        self.vel = np.zeros_like(self.uv)
        self.margin, self.n_events, self.min_new, self.horizon = float(margin_px), n_events, min_new, horizon_s
        self.search = float(search_px)
        self.t = float(t0)  # the time of the positions
        self.buf = np.zeros((3, 0))  # x, y (pixel centres), t (s) of the recent events

    def update(self, events: np.ndarray, t: float, radii: np.ndarray) -> np.ndarray:
        """The positions at ``t`` from the interval's ``events`` (``radii`` the discs' now)."""
        t_a, self.t = self.t, t
        new = np.stack(
            [
                events["x"].astype(float) + 0.5,
                events["y"].astype(float) + 0.5,
                events["timestamp"].astype(float) * 1e-6,
            ]
        )
        buf = np.concatenate([self.buf, new], axis=1)
        # the recent ones, and no more than a fit can take (the interval's, or the latest n_events a mark)
        keep = max(new.shape[1], 4 * self.n_events * self.uv.shape[1])
        self.buf = buf = buf[:, -keep:][:, buf[2, -keep:] >= t - self.horizon]
        if buf.shape[1]:
            ex, ey, et = buf[0], buf[1], buf[2] - t
            # each event belongs to the mark it is nearest to (from the last positions)
            owner = np.argmin(np.hypot(ex[:, None] - self.uv[0][None, :], ey[:, None] - self.uv[1][None, :]), axis=1)
            for i in range(self.uv.shape[1]):
                self._fit(i, ex, ey, et, float(radii[i]), t - t_a, owner == i)
        return self.uv.copy()

    def _fit(self, i, ex, ey, et, r, dt, own) -> None:
        p0 = self.uv[:, i]
        p, v = p0 + self.vel[:, i] * dt, self.vel[:, i].copy()
        moved = float(np.hypot(*v)) * dt
        reach = r + self.margin + moved + self.search
        fitted = None
        for it in range(4):
            near = np.hypot(ex - p[0] - v[0] * et, ey - p[1] - v[1] * et) < reach
            if it == 0:  # and the interval's events around the last position (a reversed motion)
                near |= (et >= -dt) & (np.hypot(ex - p0[0], ey - p0[1]) < r + self.margin + 2 * moved + self.search)
            idx = np.flatnonzero(near & own)
            recent = int(np.count_nonzero(et[idx] >= -dt))
            if recent < self.min_new or idx.size < MIN_FIT:
                break
            if recent < self.n_events:  # the buffer is in time order: the latest n_events
                idx = idx[-self.n_events :]
            else:
                idx = idx[et[idx] >= -dt]
            tt = et[idx]
            if np.ptp(tt) < 1e-6:  # all at once: the mean, no speed
                p, v = np.array([ex[idx].mean(), ey[idx].mean()]), np.zeros(2)
            else:
                A = np.stack([np.ones_like(tt), tt], axis=1)
                sol = np.linalg.lstsq(A, np.stack([ex[idx], ey[idx]], axis=1), rcond=None)[0]
                p, v = sol[0], sol[1]
            fitted = (p, v)
            reach = r + self.margin  # now along the fitted track
        if fitted is not None:
            self.uv[:, i], self.vel[:, i] = fitted
        else:
            self.vel[:, i] = 0.0
