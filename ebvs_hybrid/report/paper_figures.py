"""The figures of the paper page (:mod:`ebvs_hybrid.report.reproduce`), rendered to PNG bytes.

:func:`experiment_figures` draws, for one paper experiment, the figures of
:mod:`ebvs_hybrid.report.figures` the page shows (the 3D paths, the visibility margins and,
per strategy, seed Fig. 7/11, Fig. 8, Fig. 9 and, for the seed's strategy, the hybrid time
domain); :func:`moving_figures` the moving-target section's two. Nothing here runs a
simulation, writes a file or builds HTML: each figure is a :class:`Shot` (file name, caption,
PNG bytes), written by the runner and embedded by the page.

Example
-------
>>> import ebvs_hybrid
>>> from ebvs_hybrid.scenario.definition import load_scenario
>>> sc = load_scenario("paper-5.2")
>>> r = {"predict": ebvs_hybrid.simulate(sc, strategy="predict", engine="sampled")}
>>> sorted(experiment_figures(Experiment("paper-5.2", "§5.2", "t", ("10", "11", "8"), "predict"), sc, r))
['predict_fig9', 'predict_hybrid_time', 'predict_image', 'predict_joint_rates', 'predict_velocity', 'trajectory3d', 'visibility']
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from matplotlib.figure import Figure

from ebvs_hybrid.hybrid.strategies import predicting_modes
from ebvs_hybrid.report import figures
from ebvs_hybrid.report.html import png_bytes

__all__ = ["Experiment", "Shot", "experiment_figures", "moving_figures", "motion_figure", "joint_rates_figure"]


class Experiment(NamedTuple):
    """One paper experiment: its scenario, the seed's section and title, the seed's figure
    numbers (3D, image, velocity) and the seed's own strategy."""

    scenario: str
    section: str
    title: str
    seed_figs: tuple[str, str, str]
    seed_strategy: str


class Shot(NamedTuple):
    """One rendered figure: the PNG's file name, its caption and its bytes."""

    file: str
    caption: str
    png: bytes


def shot(fig: Figure, file: str, caption: str) -> Shot:
    png = png_bytes(fig)
    fig.clear()  # free the artists now: a report draws ~40 figures
    return Shot(file, caption, png)


def experiment_figures(exp: Experiment, sc, results) -> dict[str, Shot]:
    """The experiment's figures, keyed ``trajectory3d``, ``visibility``, ``<strategy>_image``,
    ``<strategy>_velocity``, ``<strategy>_fig9`` (runs with an OFF span) and
    ``<strategy>_hybrid_time`` (the seed's strategy)."""
    name, sec, figs = exp.scenario, exp.section, exp.seed_figs
    shots = {
        "trajectory3d": shot(
            figures.trajectory_3d(results, sc),
            f"{name}_trajectory3d.png",
            f"{sec}: 3D trajectory of the end-effector, all strategies, OFF pieces in red (seed Fig. {figs[0]})",
        ),
        "visibility": shot(
            figures.border_margins(results, sc),
            f"{name}_visibility.png",
            f"{sec}: smallest distance of any feature to the image border, all strategies",
        ),
    }
    for s, r in results.items():
        shots[f"{s}_image"] = shot(
            figures.image_trajectories(r, sc),
            f"{name}_{s}_image.png",
            f"{sec}, {s}: features in the image (seed Fig. {figs[1]})",
        )
        shots[f"{s}_velocity"] = shot(
            figures.velocities(r),
            f"{name}_{s}_velocity.png",
            f"{sec}, {s}: end-effector velocity (base frame) beside the camera twist, ON/OFF decisions "
            f"(seed Fig. {figs[2]})",
        )
        if r.metrics["off_intervals"]:
            shots[f"{s}_fig9"] = shot(
                figures.fig9(r),
                f"{name}_{s}_fig9.png",
                f"{sec}, {s}: zoom on the end-effector's linear velocity with the detector's decisions (seed Fig. 9)",
            )
        if sc.robot.qd_max is not None:
            shots[f"{s}_joint_rates"] = shot(
                joint_rates_figure(r, sc),
                f"{name}_{s}_joint_rates.png",
                f"{sec}, {s}: each joint's commanded and performed rate against its speed limit "
                f"({'limits on, ' + sc.saturation.value if sc.limits else 'the ideal arm'})",
            )
        if s == exp.seed_strategy:
            shots[f"{s}_hybrid_time"] = shot(
                figures.hybrid_time_domain(r),
                f"{name}_{s}_hybrid_time.png",
                f"{sec}, {s}: the hybrid time domain of the arc, j against t (flows and jumps, as HyEQ draws it)",
            )
    return shots


def joint_rates_figure(result, sc) -> Figure:
    """Each joint's rate over the run as a fraction of its speed limit, ``q̇ᵢ / q̇ᵢmax``: the
    rate controller's command (dashed) and what the joint performs (solid, saturated when the
    scenario's limits are on), the limits ±1 drawn; the OFF spans shaded."""
    commanded, performed = result.joint_rates()
    qd_max = sc.robot.qd_max
    fig = Figure(figsize=(12.5, 4.2), layout="constrained")
    ax = fig.subplots()
    for i in range(commanded.shape[1]):
        colour = f"C{i}"
        ax.plot(result.t, commanded[:, i] / qd_max[i], color=colour, ls="--", lw=0.9)
        ax.plot(result.t, performed[:, i] / qd_max[i], color=colour, lw=1.4, label=f"q{i + 1}")
    for y in (-1.0, 1.0):
        ax.axhline(y, color="k", lw=1.0)
    off = result.mode != "ON"
    if off.any():
        ax.fill_between(result.t, 0, 1, where=off, transform=ax.get_xaxis_transform(), color="0.9", step="post")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("q̇ᵢ / q̇ᵢmax")
    ax.set_title(
        f"{figures.plain(sc.name)}, {figures.plain(result.strategy)}: joint rates against their limits "
        "(dashed: commanded; solid: performed; grey: OFF)",
        fontsize=12,
    )
    _legend_right(ax)
    return fig


def _legend_right(ax):
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, fontsize=10)


def motion_figure(results, sc) -> Figure:
    """The pushed plate's displacement over time and the prediction error
    ``‖s_ctrl(t) - s(t)‖∞`` of the strategies that predict."""
    m = sc.target_motion
    fig = Figure(figsize=(12.5, 6.0), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    t_end = max(float(r.t[-1]) for r in results.values())
    t_show = min(t_end, max(2.0, 4 * (m.t_stop or m.t_push)))
    ts = np.linspace(0.0, t_show, 800)
    xyz = np.array([m.planar(t) for t in ts])
    ax1.plot(ts, 100 * xyz[:, 0], label="x (o frame)")
    ax1.plot(ts, 100 * xyz[:, 1], label="y (o frame)")
    for tb in m.bounces():
        ax1.axvline(tb, color="k", ls=":", lw=0.8)
    ax1.axvline(m.t_push, color="tab:red", ls="--", lw=0.8, label="push")
    ax1.set_ylabel("plate displacement [cm]")
    _legend_right(ax1)
    ax1.set_title(
        f"{figures.plain(sc.name)}: the plate (bounces dotted) and the controller's prediction error", fontsize=12
    )
    for s, r in results.items():
        cf = getattr(r, "controller_features", None)
        if cf is None:
            continue
        pred = np.isin(r.mode, predicting_modes())
        if not pred.any():
            continue
        d = np.abs(cf - r.features).reshape(len(r.t), -1)
        d = np.where(np.isfinite(d), d, -np.inf).max(axis=1)
        err = np.where(pred & np.isfinite(d), d, np.nan)
        keep = r.t <= t_show
        st = figures.strategy_style(s)
        ax2.plot(r.t[keep], err[keep], color=st.colour, linestyle=st.linestyle, label=figures.plain(s))
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("‖s_ctrl − s‖∞ [px]")
    if ax2.get_legend_handles_labels()[0]:
        _legend_right(ax2)
    return fig


def moving_figures(results, sc) -> list[Shot]:
    """The moving-target section's figures: the plate and the prediction error; predict's image."""
    return [
        shot(
            motion_figure(results, sc),
            f"{sc.name}_motion.png",
            f"{sc.name}: the plate's displacement and the prediction error over time",
        ),
        shot(
            figures.image_trajectories(results["predict"], sc),
            f"{sc.name}_predict_image.png",
            f"{sc.name}, predict: features in the image (the plate moved while the controller predicted)",
        ),
    ]
