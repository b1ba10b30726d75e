"""The seed's result figures (§5, Fig. 6–11), drawn from a :class:`SimulationResult`.

Figures only *read* results: nothing here runs or changes a simulation. Every function
returns a :class:`matplotlib.figure.Figure` built without ``pyplot`` (no global state, no
screen needed; save it with ``fig.savefig(...)``, which renders with Agg).

- :func:`trajectory_3d` — seed Fig. 6 (§5.1) and Fig. 10 (§5.2): 3D path of the end-effector.
- :func:`image_trajectories` — seed Fig. 7 (§5.1) and Fig. 11 (§5.2): features in the image,
  the ON regions and the events E1…En.
- :func:`velocities` — seed Fig. 8 (§5.1; linear and angular velocity) and Fig. 9 (the
  zoom with the detector's ON/OFF decisions shaded green/red and the events marked).
- :func:`border_margins` — not in the seed: the visibility study, the smallest distance of
  any feature to the image border over time, per strategy.

Artists that tests (and readers) may want to find carry a ``gid``:
``"event-label"`` (the E1…En texts), ``"event-line"``, ``"off-span"``, ``"on-span"``,
``"band"``, ``"square"``, ``"desired"``, ``"start"``.

Example
-------
>>> import ebvs_hybrid
>>> from ebvs_hybrid.figures import velocities
>>> r = ebvs_hybrid.simulate("paper-5.1", strategy="hold", engine="sampled")
>>> len(velocities(r).axes)
2
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Rectangle
from matplotlib.transforms import blended_transform_factory

from .metrics import border_margin, off_spans, on_spans
from .strategies import plugin

__all__ = ["trajectory_3d", "image_trajectories", "velocities", "border_margins", "event_sample", "strategy_style"]

def strategy_style(name) -> tuple[str | None, str, str]:
    """``(colour, label, linestyle)`` of a strategy, from its plug-in
    (:mod:`ebvs_hybrid.strategies`); an unregistered name gets matplotlib's next colour."""
    try:
        p = plugin(name)
    except (KeyError, ValueError):
        return None, str(name), "-"
    return p.colour, p.label, p.linestyle


FEATURE_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red")
ON_COLOR, OFF_COLOR = "tab:green", "tab:red"


def _title(result) -> str:
    return f"{result.scenario} — {result.strategy} ({result.engine} engine)"


def event_sample(result, crossing) -> int:
    """Index of the sample at a crossing: the sample just after the jump (same ``t``, the
    crossing's ``j``) when the arc has it, else the sample nearest in time."""
    k = np.flatnonzero((result.t == crossing.t) & (result.j == crossing.j))
    if k.size:
        return int(k[0])
    return int(np.argmin(np.abs(result.t - crossing.t)))


# ----------------------------------------------------------------------------- Fig. 6, 10
def trajectory_3d(results_by_strategy, scenario) -> Figure:
    """Seed Fig. 6 (§5.1, without prediction) and Fig. 10 (§5.2, with prediction): the 3D
    path of the robot's end-effector (the flange origin, ``fkine(q)``, base frame, m) for
    each strategy; the start marked with a circle, the desired position ``fkine(q*)`` with
    a blue cross.

    ``results_by_strategy`` maps a strategy name to its result (a single result is accepted
    too). Returns a figure with one 3D axes.
    """
    if not isinstance(results_by_strategy, Mapping):
        results_by_strategy = {results_by_strategy.strategy: results_by_strategy}
    fig = Figure(figsize=(7.0, 6.0), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    robot = scenario.robot
    for name, r in results_by_strategy.items():
        p = np.array([robot.fkine(q)[:3, 3] for q in r.q])
        color, label, ls = strategy_style(name)
        (line,) = ax.plot(p[:, 0], p[:, 1], p[:, 2], color=color, ls=ls, lw=1.8, label=f"{label}: {r.outcome}")
        ax.scatter(*p[0], color=line.get_color(), marker="o", s=30, depthshade=False, gid="start")
        ax.scatter(*p[-1], color=line.get_color(), marker=".", s=30, depthshade=False)
    p_star = robot.fkine(scenario.q_star)[:3, 3]
    ax.scatter(*p_star, color="blue", marker="x", s=90, linewidths=2.5, depthshade=False, gid="desired",
               label="desired position fkine(q*)")
    ax.scatter([], [], [], color="k", marker="o", s=30, label="start")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(f"{scenario.name}: end-effector 3D trajectory (base frame)")
    ax.legend(loc="upper left", fontsize=8)
    return fig


# ----------------------------------------------------------------------------- Fig. 7, 11
def image_trajectories(result, scenario) -> Figure:
    """Seed Fig. 7 (§5.1) and Fig. 11 (§5.2): the four features' paths in the 640×480 image
    (origin top-left, v pointing down), the ON border band shaded green, the four inner ON
    squares centred on ``s*``, the desired features (crosses), the start (circles) and the
    events labelled E1…En at the position of the crossing feature at the event time.

    Returns a figure with one axes holding exactly one ``"event-label"`` text per event.
    """
    reg = scenario.regions
    W, H, b, sq = reg.width, reg.height, reg.band, reg.square
    fig = Figure(figsize=(7.6, 6.2), layout="constrained")
    ax = fig.add_subplot()
    band_style = dict(facecolor=ON_COLOR, alpha=0.18, edgecolor="none", gid="band")
    for x, y, w, h in ((0, 0, W, b), (0, H - b, W, b), (0, b, b, H - 2 * b), (W - b, b, b, H - 2 * b)):
        ax.add_patch(Rectangle((x, y), w, h, **band_style))
    ax.add_patch(Rectangle((b, b), W - 2 * b, H - 2 * b, fill=False, edgecolor=ON_COLOR, lw=0.8, ls="--"))
    ax.add_patch(Rectangle((0, 0), W, H, fill=False, edgecolor="k", lw=1.2))
    s_star = reg.s_star
    for i in range(s_star.shape[1]):
        ax.add_patch(Rectangle((s_star[0, i] - sq / 2, s_star[1, i] - sq / 2), sq, sq, facecolor=ON_COLOR,
                               alpha=0.18, edgecolor=ON_COLOR, lw=1.0, gid="square"))
    uv = result.features
    for i in range(uv.shape[2]):
        c = FEATURE_COLORS[i % len(FEATURE_COLORS)]
        ok = np.all(np.isfinite(uv[:, :, i]), axis=1)
        ax.plot(uv[ok, 0, i], uv[ok, 1, i], color=c, lw=1.5, label=f"feature {i + 1}")
        ax.plot(uv[0, 0, i], uv[0, 1, i], "o", color=c, ms=6, mfc="white", gid="start")
    ax.plot(s_star[0], s_star[1], "x", color="blue", ms=9, mew=2.2, ls="none", label="desired s*", gid="desired")
    ax.plot([], [], "o", color="k", mfc="white", ls="none", label="start")
    placed = []
    for n, ev in enumerate(result.events, start=1):
        k = event_sample(result, ev)
        u, v = uv[k, :, ev.feature - 1]
        ax.plot(u, v, "D", color="k", ms=4)
        # Events a frame apart sit at nearly the same point: put the later label on the other side.
        near = sum(1 for pu, pv in placed if abs(pu - u) < 25 and abs(pv - v) < 15)
        placed.append((u, v))
        offset = (6, -8) if near % 2 == 0 else (-26, 6)
        ax.annotate(f"E{n}", (u, v), xytext=offset, textcoords="offset points", fontsize=10, fontweight="bold",
                    gid="event-label", bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="k", lw=0.6, alpha=0.85))
    ax.text(W / 2, b / 2, "ON (band)", ha="center", va="center", fontsize=8, color="darkgreen")
    ax.text(b + 6, b + 6, "OFF", ha="left", va="top", fontsize=9, color=OFF_COLOR)
    ax.set_xlim(0, W)
    ax.set_ylim(H, 0)  # v down, origin top-left
    ax.set_aspect("equal")
    ax.xaxis.tick_top()
    ax.xaxis.set_label_position("top")
    ax.set_xlabel("u [px]")
    ax.set_ylabel("v [px]")
    ax.set_title(f"{_title(result)}: features in the image, {len(result.events)} events", fontsize=10)
    ax.legend(loc="lower left", fontsize=7, ncol=3, framealpha=0.85)
    return fig


# ----------------------------------------------------------------------------- Fig. 8, 9
def velocities(result) -> Figure:
    """Seed Fig. 8 (§5.1: a) linear, b) angular camera velocity) with the shading of seed
    Fig. 9: the commanded camera twist (camera frame) against time (a zero-order hold per
    frame on the sampled engine, the flow's samples joined on the continuous one),
    ON spans shaded green and OFF spans shaded red (one ``"off-span"`` patch per
    interval of :func:`ebvs_hybrid.metrics.off_spans` in each panel), and the events as
    vertical lines labelled E1…En (labels on the top panel).

    Returns a figure with two axes (linear, angular).
    """
    t, tw = result.t, result.twist
    ok = np.all(np.isfinite(tw), axis=1)
    fig = Figure(figsize=(8.5, 6.0), layout="constrained")
    ax_v, ax_w = fig.subplots(2, 1, sharex=True)
    panels = ((ax_v, slice(0, 3), ("vx", "vy", "vz"), "linear velocity [m/s]"),
              (ax_w, slice(3, 6), ("wx", "wy", "wz"), "angular velocity [rad/s]"))
    offs, ons = off_spans(t, result.mode), on_spans(t, result.mode)
    # The sampled engine commands a zero-order hold per frame; the continuous one a flow.
    style = "steps-post" if result.engine == "sampled" else "default"
    for ax, sl, names, ylabel in panels:
        for t0, t1, _ in ons:
            ax.axvspan(t0, t1, color=ON_COLOR, alpha=0.12, lw=0, gid="on-span")
        for t0, t1, _ in offs:
            ax.axvspan(t0, t1, color=OFF_COLOR, alpha=0.18, lw=0, gid="off-span")
        for c, name in zip(("tab:blue", "tab:orange", "tab:green"), names):
            k = sl.start + names.index(name)
            ax.plot(t[ok], tw[ok, k], drawstyle=style, color=c, lw=1.4, label=name)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    trans = blended_transform_factory(ax_v.transData, ax_v.transAxes)
    span = max(float(t[-1] - t[0]), 1e-12)
    level, last = 0, -np.inf
    for n, ev in enumerate(result.events, start=1):
        for ax in (ax_v, ax_w):
            ax.axvline(ev.t, color="k", lw=0.8, ls=":", gid="event-line")
        # Labels of events closer than 4 % of the run alternate between two rows.
        level = (level + 1) % 2 if (ev.t - last) < 0.04 * span else 0
        last = ev.t
        ax_v.text(ev.t, 1.01 + 0.07 * level, f"E{n}", transform=trans, ha="center", va="bottom", fontsize=9,
                  fontweight="bold", gid="event-label")
    handles, labels = ax_v.get_legend_handles_labels()
    handles += [Patch(color=ON_COLOR, alpha=0.25), Patch(color=OFF_COLOR, alpha=0.3)]
    labels += ["ON (IBVS on images)", f"OFF ({_off_name(result)})"]
    ax_v.legend(handles, labels, loc="upper right", fontsize=8, ncol=2)
    ax_w.legend(loc="upper right", fontsize=8)
    ax_w.set_xlabel("t [s]")
    ax_w.set_xlim(t[0], t[-1])
    fig.suptitle(f"{_title(result)}: commanded camera velocity, {len(offs)} OFF interval{'' if len(offs) == 1 else 's'}", fontsize=10)
    return fig


def _off_name(result) -> str:
    try:
        return plugin(result.strategy).help or "none"
    except (KeyError, ValueError):
        return "none"


# ------------------------------------------------------------------------ visibility study
def border_margins(results_by_strategy, scenario) -> Figure:
    """The visibility study: for each strategy, the smallest distance of any feature to the
    image border (px) against time, with the ON band's inner edge (``band`` px) and the
    border (0 px) drawn. A curve that reaches 0 lost a feature.

    Returns a figure with one axes; one line per strategy, ``gid`` ``"margin"``.
    """
    if not isinstance(results_by_strategy, Mapping):
        results_by_strategy = {results_by_strategy.strategy: results_by_strategy}
    fig = Figure(figsize=(8.5, 3.8), layout="constrained")
    ax = fig.add_subplot()
    for name, r in results_by_strategy.items():
        color, label, ls = strategy_style(name)
        m = border_margin(r)
        ax.plot(r.t, m, color=color, ls=ls, lw=1.6, gid="margin", label=f"{label}: min {np.nanmin(m):.1f} px")
    ax.axhline(scenario.regions.band, color=ON_COLOR, ls="--", lw=1, label=f"band edge ({scenario.regions.band:g} px)")
    ax.axhline(0.0, color="k", lw=1, label="image border")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("min distance to border [px]")
    ax.set_title(f"{scenario.name}: visibility margin of the features")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return fig
