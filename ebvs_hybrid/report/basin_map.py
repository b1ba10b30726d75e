"""The basin map's figures and the report's section (:mod:`ebvs_hybrid.analysis.basin`).

One figure per strategy: the G × G cells over the offsets of joints I (x) and J (y), coloured
by outcome (the report's outcome colours, :data:`~ebvs_hybrid.report.study_plots.OUTCOME_COLOURS`)
or by a metric (time to converge, events, smallest border margin; grey where there is none),
the boundary of the converged set drawn as a black contour, the scenario's start (offset 0, 0)
a white star and the desired pose q* a blue cross (named in the legend when off the map).
Nothing here runs a simulation; :func:`basin_section` builds HTML only.

>>> metric_label("margin")
'smallest border margin [px]'
"""

from __future__ import annotations

from html import escape

import numpy as np
from matplotlib.figure import Figure

from ebvs_hybrid.analysis.basin import Basin, Metric
from ebvs_hybrid.report.figures import plain
from ebvs_hybrid.report.html import figure_html, png_bytes
from ebvs_hybrid.report.study_plots import FONT, OUTCOME_COLOURS, outcome_colour

__all__ = ["basin_figure", "basin_pngs", "basin_section", "metric_label"]

_LABELS = {
    "outcome": "outcome",
    "time": "time to converge [s]",
    "events": "events",
    "margin": "smallest border margin [px]",
}


def metric_label(metric) -> str:
    """The colour bar's label of a metric."""
    return _LABELS[Metric(metric).value]


def _edges(d: np.ndarray) -> np.ndarray:
    step = d[1] - d[0]
    return np.concatenate([d - step / 2, [d[-1] + step / 2]])


def _outcome_cells(ax, outcomes: np.ndarray, edges: np.ndarray) -> list:
    """Cells coloured by outcome; a legend entry per outcome present, with its count."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    order = list(OUTCOME_COLOURS)
    names = sorted(set(outcomes.flat), key=lambda o: (order.index(o) if o in order else len(order), o))
    index = np.vectorize(names.index, otypes=[float])(outcomes)
    cmap = ListedColormap([outcome_colour(n) for n in names])
    ax.pcolormesh(edges, edges, index.T, cmap=cmap, vmin=-0.5, vmax=len(names) - 0.5, gid="cells")
    return [
        Patch(color=outcome_colour(n), label=f"{n.replace('_', ' ')} ({int((outcomes == n).sum())})") for n in names
    ]


def basin_figure(b: Basin, strategy: str, metric=Metric.OUTCOME) -> Figure:
    """The basin map of one strategy (see the module docstring)."""
    metric = Metric(metric)
    d, edges = b.offsets, _edges(b.offsets)
    outcomes = b.values(strategy, Metric.OUTCOME)
    # Fixed margins in inches (the legend and the colour bar beside a square map, the title above).
    W, H, left, bottom, side = 10.5 + 1.4 * (metric is not Metric.OUTCOME), 6.8, 0.8, 0.7, 5.4
    fig = Figure(figsize=(W, H))  # 1575 px wide at 150 dpi
    ax = fig.add_axes((left / W, bottom / H, side / W, side / H))
    legend_x = left + side + 0.25
    handles = []
    if metric is Metric.OUTCOME:
        handles = _outcome_cells(ax, outcomes, edges)
    else:
        import matplotlib

        cmap = matplotlib.colormaps["viridis"].with_extremes(bad="0.85")
        vals = np.ma.masked_invalid(b.values(strategy, metric))
        lo, hi = _robust_range(vals.compressed())
        mesh = ax.pcolormesh(edges, edges, vals.T, cmap=cmap, vmin=lo, vmax=hi, gid="cells")
        cax = fig.add_axes((legend_x / W, bottom / H, 0.22 / W, side / H))
        fig.colorbar(mesh, cax=cax, label=metric_label(metric) + " (grey: none; clipped at 2 %, 98 %)")
        legend_x += 1.3
    converged = outcomes == "converged"
    if 0 < converged.sum() < converged.size:  # the boundary of the converged set
        ax.contour(d, d, converged.T.astype(float), levels=[0.5], colors="k", linewidths=1.8)
        handles.append(_line("k", "-", "boundary of the converged set"))
    ax.plot(0, 0, "*", ms=18, mfc="white", mec="k", mew=1.4, ls="none", gid="start")
    handles.append(_line("white", "none", "start q0 (offset 0, 0)", "*", "k"))
    (x, y), r = b.desired_deg, b.range_deg
    inside = abs(x) <= r and abs(y) <= r
    if inside:
        ax.plot(x, y, "X", ms=14, mfc="tab:blue", mec="white", mew=1.4, ls="none", gid="desired")
    where = "" if inside else ", off the map"
    label = f"joints {b.joints[0]}, {b.joints[1]} at the desired pose q*\n({x:+.1f}°, {y:+.1f}°{where})"
    handles.append(_line("tab:blue", "none", label, "X", "white"))
    ax.set(xlim=(edges[0], edges[-1]), ylim=(edges[0], edges[-1]), aspect="equal")
    i, j = b.joints
    ax.set_xlabel(f"offset of joint {i} [deg]", fontsize=FONT)
    ax.set_ylabel(f"offset of joint {j} [deg]", fontsize=FONT)
    valid = int((outcomes != "invalid_start").sum())
    title = (
        f"{plain(b.scenario)}, {plain(strategy)}: {int(converged.sum())}/{valid} valid starts converge "
        f"({b.grid}×{b.grid} starts, {b.engine} engine)"
    )
    fig.text(left / W, (bottom + side + 0.2) / H, title, fontsize=FONT + 1, ha="left", va="bottom")
    fig.legend(handles=handles, loc="upper left", bbox_to_anchor=(legend_x / W, (bottom + side) / H), fontsize=FONT - 1)
    return fig


def _robust_range(v: np.ndarray) -> tuple[float, float]:
    """The 2nd and 98th percentiles (one far-off run does not wash the map out)."""
    if v.size == 0:
        return 0.0, 1.0
    lo, hi = (float(x) for x in np.percentile(v, [2, 98]))
    return (lo, hi) if hi > lo else (lo - 0.5, lo + 0.5)


def _line(colour, ls, label, marker=None, edge=None):
    from matplotlib.lines import Line2D

    kw = dict(marker=marker, mec=edge, ms=12, mfc=colour) if marker else {}
    return Line2D([], [], color="k" if marker else colour, ls=ls, label=label, **kw)


def basin_pngs(b: Basin, metric=Metric.OUTCOME, dpi: int = 150) -> dict:
    """Strategy → the PNG bytes of its :func:`basin_figure`."""
    return {s: png_bytes(basin_figure(b, s, metric), dpi) for s in b.cells}


def basin_section(maps: list, grid: int, range_deg: float, joints) -> str:
    """The report's basin section; ``maps``: ``(section, Basin, {strategy: (file, png)}, csv file)``
    per paper scenario."""
    i, j = joints
    body = [
        f"<p>How runs end over a {grid} × {grid} grid of offsets of joints {i} and {j} within "
        f"±{range_deg:g}° (the other joints at the scenario's start; sampled engine, "
        "<code>ebvs_hybrid.analysis.basin</code>): the same as <code>ebvs basin SCENARIO --joints "
        f"{i},{j} --range {range_deg:g} --grid {grid}</code>. Cells are coloured by outcome, the black "
        "line bounds the converged set, the star is the scenario's start and the blue cross the "
        "desired pose.</p>"
    ]
    for section, b, shots, csv_file in maps:
        body.append(f'<h3 id="basin-{escape(b.scenario)}">{escape(section)} (<code>{escape(b.scenario)}</code>)</h3>')
        for s, (file, png) in shots.items():
            body.append(figure_html(png, file, f"{section}: basin map of {s}"))
        body.append(f"<p>Cells in <code>{escape(csv_file)}</code>.</p>")
    return '<section id="basin-map">\n<h2>Basin maps</h2>\n' + "\n".join(body) + "\n</section>"
