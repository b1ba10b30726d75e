"""The seed's result figures (§5, Fig. 6–11) and the hybrid time domain, drawn from a
:class:`SimulationResult`.

Figures only *read* results: nothing here runs or changes a simulation. Every function
returns a :class:`matplotlib.figure.Figure` built without ``pyplot`` (no global state, no
screen needed; save it with ``fig.savefig(...)``, which renders with Agg). Each strategy has
one colour, line style and marker everywhere (its plug-in's, :func:`strategy_style`); each
feature one colour (:data:`FEATURE_COLORS`), also for its square; legends sit outside the
data; at the reports' 100 dpi every figure is at least 1200 px wide.

- :func:`trajectory_3d` — seed Fig. 6 (§5.1) and Fig. 10 (§5.2): 3D path of the end-effector,
  the blind (OFF) pieces drawn over it in red.
- :func:`image_trajectories` — seed Fig. 7 (§5.1) and Fig. 11 (§5.2): features in the image,
  the ON regions and the events E1…En.
- :func:`velocities` — seed Fig. 8: the end-effector velocity in the robot base frame (as the
  seed plots it) beside the commanded camera twist, ON/OFF shaded, events marked.
- :func:`fig9` — seed Fig. 9: the zoom on the end-effector's linear velocity around the OFF
  spans, the detector's decisions shaded green (ON) and red (OFF), the events marked.
- :func:`hybrid_time_domain` — the arc's hybrid time domain, ``j`` against ``t`` (flows
  horizontal, jumps vertical), as the HyEQ toolbox draws it.
- :func:`border_margins` — not in the seed: the visibility study, the smallest distance of
  any feature to the image border over time, per strategy.

Artists that tests (and readers) may want to find carry a ``gid``:
``"event-label"`` (the E1…En texts), ``"event-line"``, ``"off-span"``, ``"on-span"``,
``"band"``, ``"square"``, ``"desired"``, ``"start"``, ``"off-piece"``, ``"flow"``, ``"jump"``.

Example
-------
>>> import ebvs_hybrid
>>> from ebvs_hybrid.report.figures import velocities
>>> r = ebvs_hybrid.simulate("paper-5.1", strategy="hold", engine="sampled")
>>> len(velocities(r).axes)
4
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Rectangle
from matplotlib.transforms import blended_transform_factory

from ebvs_hybrid.hybrid.metrics import border_margin, off_spans, on_spans
from ebvs_hybrid.hybrid.strategies import plugin

__all__ = [
    "trajectory_3d",
    "image_trajectories",
    "velocities",
    "fig9",
    "hybrid_time_domain",
    "border_margins",
    "event_sample",
    "strategy_style",
    "plain",
    "Style",
    "FEATURE_COLORS",
]

# Feature i's colour (the seed's four first; matplotlib's tab10 order after them, cycled beyond ten).
FEATURE_COLORS = (
    "tab:blue",
    "tab:orange",
    "tab:green",
    "tab:red",
    "tab:purple",
    "tab:brown",
    "tab:pink",
    "tab:gray",
    "tab:olive",
    "tab:cyan",
)
ON_COLOR, OFF_COLOR = "tab:green", "tab:red"
WIDE = 12.5  # in: 1250 px at the reports' 100 dpi


def plain(text) -> str:
    r"""Text from a file (a scenario's name, a strategy's name or label) as matplotlib shows it
    literally: every ``$`` escaped as ``\$``, so that no pair of them starts mathtext (where
    ``\frac``, ``^`` or ``_`` would be parsed, and a malformed one raise at draw time).
    Outside mathtext matplotlib prints ``\``, ``^`` and ``_`` as they are.

    >>> plain("cost $x_1$")
    'cost \\$x_1\\$'
    """
    return str(text).replace("$", r"\$")


class Style(NamedTuple):
    colour: str | None
    label: str
    linestyle: str
    marker: str


def strategy_style(name) -> Style:
    """A strategy's colour, label, line style and marker, from its plug-in
    (:mod:`ebvs_hybrid.hybrid.strategies`); an unregistered name gets matplotlib's next colour."""
    try:
        p = plugin(name)
    except (KeyError, ValueError):
        return Style(None, str(name), "-", "o")
    return Style(p.colour, p.label, p.linestyle, p.marker)


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def _title(result) -> str:
    return plain(f"{result.scenario} — {result.strategy} ({result.engine} engine)")


def _results(results_by_strategy) -> Mapping:
    if not isinstance(results_by_strategy, Mapping):
        return {results_by_strategy.strategy: results_by_strategy}
    return results_by_strategy


def _legend_right(ax, **kw):
    """The legend outside the axes, to their right (never over the data)."""
    return ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, fontsize=10, **kw)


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
    each strategy in its style (markers every few samples, so that identical paths stay
    visible), the OFF pieces drawn over it in translucent red (``gid`` ``"off-piece"``: the
    straight blind pieces of the seed's claim), the start marked with a circle, the desired
    position ``fkine(q*)`` with a blue cross.

    ``results_by_strategy`` maps a strategy name to its result (a single result is accepted
    too). Returns a figure with one 3D axes whose lines are the strategies' paths.
    """
    results = _results(results_by_strategy)
    fig = Figure(figsize=(WIDE, 7.5), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    robot = scenario.robot
    for rank, (name, r) in enumerate(results.items()):
        p = np.array([robot.fkine(q)[:3, 3] for q in r.q])
        st = strategy_style(name)
        every = max(1, len(p) // 12)
        (line,) = ax.plot(
            p[:, 0],
            p[:, 1],
            p[:, 2],
            color=st.colour,
            ls=st.linestyle,
            lw=2.2 - 0.3 * rank,
            marker=st.marker,
            markevery=(rank % every, every),
            ms=5,
            label=plain(f"{st.label}: {r.outcome}"),
            zorder=10 - rank,
        )
        ax.scatter(*p[0], color=line.get_color(), marker="o", s=40, depthshade=False, gid="start")
        for t0, t1, _ in off_spans(r.t, r.mode):
            k = np.flatnonzero((r.t >= t0) & (r.t <= t1))
            ax.add_collection3d(_piece3d(p[k]))
    p_star = robot.fkine(scenario.q_star)[:3, 3]
    ax.scatter(
        *p_star,
        color="blue",
        marker="x",
        s=110,
        linewidths=2.5,
        depthshade=False,
        gid="desired",
        label="desired position fkine(q*)",
    )
    ax.scatter([], [], [], color="k", marker="o", s=40, label="start")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(f"{plain(scenario.name)}: end-effector 3D trajectory (base frame)", fontsize=12)
    handles, labels = ax.get_legend_handles_labels()
    # A figure legend: constrained layout makes room for it (an axes legend outside a 3D axes is clipped).
    fig.legend(
        [*handles, Patch(color=OFF_COLOR, alpha=0.35)],
        [*labels, "OFF (blind) pieces"],
        loc="outside right upper",
        fontsize=10,
    )
    return fig


def _piece3d(points):
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    return Line3DCollection([points], colors=OFF_COLOR, linewidths=7, alpha=0.35, gid="off-piece")


# ----------------------------------------------------------------------------- Fig. 7, 11
def _regions(ax, reg):
    """The ON band (four strips), the OFF frame, and each feature's square in its colour."""
    W, H, b, sq = reg.width, reg.height, reg.band, reg.square
    band_style = dict(facecolor=ON_COLOR, alpha=0.18, edgecolor="none", gid="band")
    for x, y, w, h in ((0, 0, W, b), (0, H - b, W, b), (0, b, b, H - 2 * b), (W - b, b, b, H - 2 * b)):
        ax.add_patch(Rectangle((x, y), w, h, **band_style))
    ax.add_patch(Rectangle((b, b), W - 2 * b, H - 2 * b, fill=False, edgecolor=ON_COLOR, lw=0.8, ls="--"))
    ax.add_patch(Rectangle((0, 0), W, H, fill=False, edgecolor="k", lw=1.2))
    for i in range(reg.s_star.shape[1]):
        c = FEATURE_COLORS[i % len(FEATURE_COLORS)]
        ax.add_patch(
            Rectangle(
                (reg.s_star[0, i] - sq / 2, reg.s_star[1, i] - sq / 2),
                sq,
                sq,
                facecolor=c,
                alpha=0.15,
                edgecolor=c,
                lw=1.4,
                gid="square",
            )
        )
    ax.text(W / 2, b / 2, "ON (band)", ha="center", va="center", fontsize=10, color="darkgreen")
    ax.text(b + 6, b + 6, "OFF", ha="left", va="top", fontsize=11, color=OFF_COLOR)


def image_trajectories(result, scenario) -> Figure:
    """Seed Fig. 7 (§5.1) and Fig. 11 (§5.2): the N features' paths in the image (origin
    top-left, v pointing down), the ON border band shaded green, each feature's inner ON
    square centred on ``s*`` in the feature's colour, the desired features (crosses), the
    start (circles) and the events labelled E1…En at the position of the crossing feature at
    the event time.

    Returns a figure with one axes holding exactly one ``"event-label"`` text per event.
    """
    reg = scenario.regions
    fig = Figure(figsize=(WIDE, 7.2), layout="constrained")
    ax = fig.add_subplot()
    _regions(ax, reg)
    uv = result.features
    for i in range(uv.shape[2]):
        c = FEATURE_COLORS[i % len(FEATURE_COLORS)]
        ok = np.all(np.isfinite(uv[:, :, i]), axis=1)
        ax.plot(uv[ok, 0, i], uv[ok, 1, i], color=c, lw=1.8, label=f"feature {i + 1} (and its square)")
        ax.plot(uv[0, 0, i], uv[0, 1, i], "o", color=c, ms=7, mfc="white", gid="start")
    ax.plot(
        reg.s_star[0], reg.s_star[1], "x", color="blue", ms=10, mew=2.4, ls="none", label="desired s*", gid="desired"
    )
    ax.plot([], [], "o", color="k", mfc="white", ls="none", label="start")
    placed: list[tuple[float, float]] = []
    for n, ev in enumerate(result.events, start=1):
        k = event_sample(result, ev)
        u, v = uv[k, :, ev.feature - 1]
        ax.plot(u, v, "D", color="k", ms=5)
        # Events a frame apart sit at nearly the same point: put the later label on the other side.
        near = sum(abs(pu - u) < 25 and abs(pv - v) < 15 for pu, pv in placed)
        placed.append((u, v))
        offset = (7, -9) if near % 2 == 0 else (-28, 7)
        ax.annotate(
            f"E{n}",
            (u, v),
            xytext=offset,
            textcoords="offset points",
            fontsize=12,
            fontweight="bold",
            gid="event-label",
            bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="k", lw=0.6, alpha=0.85),
        )
    ax.set_xlim(0, reg.width)
    ax.set_ylim(reg.height, 0)  # v down, origin top-left
    ax.set_aspect("equal")
    ax.xaxis.tick_top()
    ax.xaxis.set_label_position("top")
    ax.set_xlabel("u [px]")
    ax.set_ylabel("v [px]")
    ax.set_title(f"{_title(result)}: features in the image, {_plural(len(result.events), 'event')}", fontsize=12)
    _legend_right(ax)
    return fig


# ----------------------------------------------------------------------------- Fig. 8, 9
def _shade(ax, result):
    for t0, t1, _ in on_spans(result.t, result.mode):
        ax.axvspan(t0, t1, color=ON_COLOR, alpha=0.12, lw=0, gid="on-span")
    for t0, t1, _ in off_spans(result.t, result.mode):
        ax.axvspan(t0, t1, color=OFF_COLOR, alpha=0.18, lw=0, gid="off-span")


def _events(axes, result, label_ax):
    """Event lines on every axes, labels E1…En on ``label_ax`` (close events on two rows)."""
    trans = blended_transform_factory(label_ax.transData, label_ax.transAxes)
    span = max(float(result.t[-1] - result.t[0]), 1e-12)
    level, last = 0, -np.inf
    for n, ev in enumerate(result.events, start=1):
        for ax in axes:
            ax.axvline(ev.t, color="k", lw=0.8, ls=":", gid="event-line")
        level = (level + 1) % 2 if (ev.t - last) < 0.04 * span else 0
        last = ev.t
        label_ax.text(
            ev.t,
            1.01 + 0.08 * level,
            f"E{n}",
            transform=trans,
            ha="center",
            va="bottom",
            fontsize=11,
            fontweight="bold",
            gid="event-label",
        )


def _components(ax, t, values, names, drawstyle):
    ok = np.all(np.isfinite(values), axis=1)
    for c, k, name in zip(("tab:blue", "tab:orange", "tab:green"), range(3), names):
        ax.plot(t[ok], values[ok, k], drawstyle=drawstyle, color=c, lw=1.6, label=name)
    ax.axhline(0.0, color="k", lw=0.5)
    ax.grid(alpha=0.3)


def _decision_handles(result):
    """Legend entries for the shading: ON, and OFF when the run has an OFF span."""
    if not off_spans(result.t, result.mode):
        return [Patch(color=ON_COLOR, alpha=0.25)], ["ON (IBVS on images)"]
    return (
        [Patch(color=ON_COLOR, alpha=0.25), Patch(color=OFF_COLOR, alpha=0.3)],
        ["ON (IBVS on images)", f"OFF ({plain(_off_name(result))})"],
    )


def velocities(result) -> Figure:
    """Seed Fig. 8: the end-effector (flange) velocity in the robot base frame, as the seed
    plots it (:meth:`SimulationResult.flange_twist`), beside the commanded camera twist
    (camera frame): linear velocity on top, angular below; a zero-order hold per frame on the
    sampled engine, the flow's samples joined on the continuous one; ON spans shaded green,
    OFF spans red (one ``"off-span"`` patch per interval of
    :func:`ebvs_hybrid.hybrid.metrics.off_spans` in each panel); the events as vertical lines
    labelled E1…En on the top panels.

    Returns a figure with four axes: end-effector linear, camera linear, end-effector
    angular, camera angular.
    """
    t = result.t
    fig = Figure(figsize=(WIDE + 2.5, 7.0), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True)
    style = "steps-post" if result.engine == "sampled" else "default"
    flange = result.flange_twist()
    for col, (tw, frame) in enumerate(((flange, "end-effector, base frame"), (result.twist, "camera, camera frame"))):
        for row, (sl, names, unit) in enumerate(
            ((slice(0, 3), ("vx", "vy", "vz"), "m/s"), (slice(3, 6), ("ωx", "ωy", "ωz"), "rad/s"))
        ):
            ax = axes[row, col]
            _shade(ax, result)
            _components(ax, t, tw[:, sl], names, style)
            ax.set_ylabel(f"{frame}\n{'linear' if row == 0 else 'angular'} velocity [{unit}]")
            if row == 1:
                ax.set_xlabel("t [s]")
        _events(axes[:, col], result, axes[0, col])
    handles, labels = axes[0, 1].get_legend_handles_labels()
    extra_h, extra_l = _decision_handles(result)
    axes[0, 1].legend(handles + extra_h, labels + extra_l, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=10)
    axes[1, 1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=10)
    axes[1, 0].set_xlim(t[0], t[-1])
    n_off = len(off_spans(t, result.mode))
    fig.suptitle(f"{_title(result)}: velocity (seed Fig. 8), {_plural(n_off, 'OFF interval')}", fontsize=12)
    return fig


def fig9(result) -> Figure:
    """Seed Fig. 9: a zoom on the end-effector's linear velocity (base frame) from shortly
    before the first OFF span to shortly after the last, each instant shaded by the
    detector's decision (green ON, red OFF) and the events marked. With ``hold`` in the base
    frame the velocity is constant in every red span, as in the seed. A run with no OFF span
    shows its whole length.

    Returns a figure with one axes.
    """
    t = result.t
    offs = off_spans(t, result.mode)
    lo, hi = (offs[0][0], offs[-1][1]) if offs else (t[0], t[-1])
    pad = 0.15 * max(hi - lo, 1e-9)
    lo, hi = max(t[0], lo - pad), min(t[-1], hi + pad)
    fig = Figure(figsize=(WIDE, 5.0), layout="constrained")
    ax = fig.add_subplot()
    _shade(ax, result)
    _components(
        ax,
        t,
        result.flange_twist()[:, :3],
        ("vx", "vy", "vz"),
        "steps-post" if result.engine == "sampled" else "default",
    )
    _events([ax], result, ax)
    ax.set_xlim(lo, hi)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("end-effector linear velocity [m/s]")
    handles, labels = ax.get_legend_handles_labels()
    extra_h, extra_l = _decision_handles(result)
    ax.legend(handles + extra_h, labels + extra_l, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=10)
    # Left-aligned (a centred title over an axes narrowed by the legend runs off the figure),
    # above the two rows of event labels.
    ax.set_title(
        f"Fig. 9 — {_title(result)}: zoom on the linear velocity, the event detector's decisions",
        fontsize=12,
        pad=50,
        loc="left",
    )
    return fig


def _off_name(result) -> str:
    try:
        return plugin(result.strategy).help or "none"
    except (KeyError, ValueError):
        return "none"


# ------------------------------------------------------------------- hybrid time domain
def hybrid_time_domain(result) -> Figure:
    """The hybrid time domain of the arc, as the HyEQ toolbox's ``plotHybrid`` draws it: the
    jump counter ``j`` against ``t``, each flow interval ``[t_j, t_{j+1}] × {j}`` a horizontal
    segment (``gid`` ``"flow"``, coloured by mode) and each jump a dashed vertical step
    (``"jump"``). Several jumps at one instant (simultaneous crossings, a bounce) stack up.

    Returns a figure with one axes.
    """
    t, j, mode = result.t, result.j, result.mode
    fig = Figure(figsize=(WIDE, 4.2), layout="constrained")
    ax = fig.add_subplot()
    start = 0
    for k in range(1, len(t) + 1):
        if k == len(t) or j[k] != j[start]:
            colour = ON_COLOR if mode[start] == "ON" else OFF_COLOR
            ax.plot([t[start], t[k - 1]], [j[start], j[start]], color=colour, lw=3, solid_capstyle="butt", gid="flow")
            if k < len(t):
                ax.plot([t[k], t[k]], [j[k - 1], j[k]], color="k", lw=0.9, ls="--", gid="jump")
            start = k
    ax.plot([], [], color=ON_COLOR, lw=3, label="flow in ON")
    ax.plot([], [], color=OFF_COLOR, lw=3, label="flow in an OFF mode")
    ax.plot([], [], color="k", lw=0.9, ls="--", label="jump (j ← j + 1)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("j (jumps)")
    ax.grid(alpha=0.3)
    ax.set_title(f"{_title(result)}: hybrid time domain, {_plural(int(j[-1]) if len(j) else 0, 'jump')}", fontsize=12)
    _legend_right(ax)
    return fig


# ------------------------------------------------------------------------ visibility study
def border_margins(results_by_strategy, scenario) -> Figure:
    """The visibility study: for each strategy (in its style), the smallest distance of any
    feature to the image border (px) against time, with the ON band's inner edge (``band``
    px) and the border (0 px) drawn. A curve that reaches 0 lost a feature.

    Returns a figure with one axes; one line per strategy, ``gid`` ``"margin"``.
    """
    results = _results(results_by_strategy)
    fig = Figure(figsize=(WIDE, 4.6), layout="constrained")
    ax = fig.add_subplot()
    for rank, (name, r) in enumerate(results.items()):
        st = strategy_style(name)
        m = border_margin(r)
        every = max(1, len(m) // 15)
        ax.plot(
            r.t,
            m,
            color=st.colour,
            ls=st.linestyle,
            marker=st.marker,
            markevery=(rank % every, every),
            ms=5,
            lw=2.0 - 0.25 * rank,
            zorder=10 - rank,
            gid="margin",
            label=f"{plain(st.label)}: min {np.nanmin(m):.1f} px",
        )
    ax.axhline(scenario.regions.band, color=ON_COLOR, ls="--", lw=1, label=f"band edge ({scenario.regions.band:g} px)")
    ax.axhline(0.0, color="k", lw=1, label="image border")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("min distance to border [px]")
    ax.set_title(f"{plain(scenario.name)}: visibility margin of the features", fontsize=12)
    ax.grid(alpha=0.3)
    _legend_right(ax)
    return fig
