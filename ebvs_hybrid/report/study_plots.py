"""The figures of the sweep page (:mod:`ebvs_hybrid.report.study`): matplotlib only, no HTML.

Each strategy is drawn in its own colour, line style and marker (its plug-in's,
:func:`~ebvs_hybrid.report.figures.strategy_style`, as in every figure of the project); legends
sit outside the data; at the page's 96 dpi every figure is at least 1200 px wide.

Example
-------
>>> fig, axes = figure(7.0, 3.4)
>>> axes.shape, bool(fig.get_figwidth() >= 12.5)
((1, 1), True)
"""

from __future__ import annotations

import math

import numpy as np

from ebvs_hybrid.report.figures import plain, strategy_style
from ebvs_hybrid.report.stats import wilson_interval

__all__ = [
    "CONVERGED_COLOUR",
    "FAILED_COLOUR",
    "INVALID_COLOUR",
    "OUTCOME_COLOURS",
    "outcome_colour",
    "colour",
    "style",
    "figure",
    "grid_figure",
    "legend_columns",
    "legend_right",
    "hist_panel",
    "basin_panel",
    "LEGEND_ROWS",
]

FONT = 11  # the sweep page's base font size [pt]

#: Outcomes' colours, on every figure that shows how runs end (the sweep page's scatter: converged,
#: failed, invalid start; the basin maps, one colour per outcome): converged green, a feature
#: lost red (the scatter's "failed"), an invalid start grey, the other failures their own.
CONVERGED_COLOUR, FAILED_COLOUR, INVALID_COLOUR = "#2ca02c", "#d62728", "0.6"
OUTCOME_COLOURS = {
    "converged": CONVERGED_COLOUR,
    "feature_left_image": FAILED_COLOUR,
    "point_behind_camera": "#9467bd",
    "joint_limit": "#ff7f0e",
    "singularity": "#8c564b",
    "local_minimum": "#e377c2",
    "camera_retreat": "#bcbd22",
    "vvs_failure": "#17becf",
    "zeno": "#1f77b4",
    "non_finite_state": "#000000",
    "timeout": "#393b79",
    "invalid_start": INVALID_COLOUR,
}


def outcome_colour(outcome: str) -> str:
    """An outcome's colour (:data:`OUTCOME_COLOURS`; a failure it does not name: the scatter's red)."""
    return OUTCOME_COLOURS.get(str(outcome), FAILED_COLOUR)


def colour(s, k: int) -> str:
    """The strategy's own colour (its plug-in, as in every figure), else matplotlib's k-th."""
    return strategy_style(s).colour or f"C{k % 10}"


def style(s, k: int) -> dict:
    """Keyword arguments for ``plot``/``errorbar``: the strategy's colour, line style, marker."""
    st = strategy_style(s)
    return dict(color=st.colour or f"C{k % 10}", linestyle=st.linestyle, marker=st.marker)


LEGEND_ROWS = 14  # entries per legend column: more strategies add columns (and width), not height


def legend_columns(n: int) -> int:
    """The columns of a legend of ``n`` entries (at most :data:`LEGEND_ROWS` per column)."""
    return max(1, -(-n // LEGEND_ROWS))


def figure(w: float = 7.0, h: float = 3.6, ncols: int = 1, nrows: int = 1, legend: int = 0, **kw):
    """A constrained-layout figure at least 12.5 in wide (the proportions kept roughly) and
    its axes as a 2D array; ``legend``: the entries of its widest legend (each column past
    the first widens the figure, so that the axes keep their size)."""
    from matplotlib.figure import Figure

    scale = max(1.0, 12.5 / w)
    extra = 1.8 * (legend_columns(legend) - 1)
    fig = Figure(figsize=(w * scale + extra, h * scale**0.6), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes


def grid_figure(ncols: int, nrows: int, panel_h: float = 2.8):
    """A figure of ``nrows × ncols`` panels laid out by fixed margins in inches (no layout
    engine: constrained layout costs several times the drawing on a grid of hundreds of
    panels), at least 12.5 in wide, room above for a figure legend and for each panel's
    two-line title and x label; its axes as a 2D array.

    >>> fig, axes = grid_figure(6, 2)
    >>> axes.shape, bool(fig.get_figwidth() >= 12.5)
    ((2, 6), True)
    """
    from matplotlib.figure import Figure

    legend, title, xlabel, left, right, gap_x = 0.5, 0.5, 0.6, 0.8, 0.2, 0.5  # inches
    w = max(12.5, 3.2 * ncols + 0.4)
    h = legend + title + nrows * panel_h + (nrows - 1) * (title + xlabel) + xlabel
    panel_w = (w - left - right - (ncols - 1) * gap_x) / ncols
    fig = Figure(figsize=(w, h))
    axes = fig.subplots(
        nrows,
        ncols,
        squeeze=False,
        gridspec_kw=dict(
            left=left / w,
            right=1 - right / w,
            top=1 - (legend + title) / h,
            bottom=xlabel / h,
            wspace=gap_x / panel_w,
            hspace=(title + xlabel) / panel_h,
        ),
    )
    return fig, axes


def upright(ax, n: int, most: int = 8) -> None:
    """Strategy names on the x axis read vertically when there are more than ``most`` (they
    would overlap side by side)."""
    if n > most:
        ax.tick_params(axis="x", labelrotation=90)


def legend_right(ax, **kw):
    """The legend outside the axes, to their right (never over the data), in columns of
    :data:`LEGEND_ROWS`; none when nothing is labelled."""
    handles = ax.get_legend_handles_labels()[0]
    if not handles:
        return None
    return ax.legend(
        loc="upper left",
        bbox_to_anchor=(1.02, 1.0),
        borderaxespad=0.0,
        fontsize=FONT - 1,
        ncols=legend_columns(len(handles)),
        **kw,
    )


def _bins(lo: float, hi: float, integer: bool):
    if integer:
        bins = np.arange(math.floor(lo), math.floor(hi) + 2) - 0.5
        return 40 if bins.size > 60 else bins
    return np.linspace(lo, hi if hi > lo else lo + 1.0, 25)


def hist_panel(ax, data_by_strategy: dict, strategies, title, xlabel, integer=False, clip_below=None, legend=True):
    """Step histograms, one per strategy (line styles differ so equal ones stay visible).
    ``clip_below``: values under it are piled into the lowest bin, and the count is noted."""
    arrays = [data_by_strategy[s] for s in strategies]
    if clip_below is not None:
        n_clip = sum(int((a < clip_below).sum()) for a in arrays)
        if n_clip:
            arrays = [np.maximum(a, clip_below) for a in arrays]
            title = (
                f"{title} ({n_clip} {'value' if n_clip == 1 else 'values'} < {clip_below:g} shown at {clip_below:g})"
            )
    allv = np.concatenate([a for a in arrays if a.size] or [np.zeros(0)])
    if allv.size == 0:
        ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
    else:
        bins = _bins(float(allv.min()), float(allv.max()), integer)
        for k, (s, a) in enumerate(zip(strategies, arrays)):
            if a.size:
                st = style(s, k)
                ax.hist(
                    a,
                    bins=bins,
                    histtype="step",
                    linewidth=2.4 - 0.5 * (k % 3),
                    linestyle=st["linestyle"],
                    color=st["color"],
                    label=f"{plain(s)} (n={a.size})",
                )
        if legend:
            ax.legend(fontsize=FONT - 2, ncols=legend_columns(len(arrays)))
    ax.set_title(title, fontsize=FONT)
    ax.set_xlabel(xlabel, fontsize=FONT)
    ax.set_ylabel("runs", fontsize=FONT)


def basin_panel(ax, edges: np.ndarray, by_strategy: dict, strategies) -> list[tuple]:
    """Success rate per ``‖dq‖`` bin and strategy: one column of bins (equal count, labelled
    by their range), in each the strategies side by side, a marker at the rate and a bar for
    its 95 % Wilson interval; the bins' counts above. ``by_strategy[s]``: ``(‖dq‖, converged)``
    arrays. Returns ``(strategy, bin, n, k)`` per bin."""
    nb = edges.size - 1
    width = 0.8 / max(1, len(strategies))
    counts = []
    for k, s in enumerate(strategies):
        x, ok = by_strategy[s]
        idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, nb - 1)
        p, err = np.full(nb, np.nan), np.zeros((2, nb))
        for b in range(nb):
            sel = idx == b
            n, kk = int(sel.sum()), int(ok[sel].sum())
            counts.append((s, b, n, kk))
            if n:
                lo, hi = wilson_interval(kk, n)
                p[b] = kk / n
                err[:, b] = (p[b] - lo, hi - p[b])
        xs = np.arange(nb) + (k - (len(strategies) - 1) / 2) * width
        st = style(s, k)
        ax.errorbar(xs, p, yerr=err, capsize=3, markersize=7, linewidth=1.6, label=plain(s), **st)
    for b in range(1, nb):
        ax.axvline(b - 0.5, color="0.85", linewidth=0.8, zorder=0)
    ax.set_xticks(range(nb), [f"{edges[b]:.1f}–{edges[b + 1]:.1f}" for b in range(nb)], fontsize=FONT - 1)
    ax.set_xlim(-0.5, nb - 0.5)
    ax.set_ylim(-0.03, 1.08)
    ax.set_xlabel("‖dq‖ bin [deg] (bins of equal count over all strategies)", fontsize=FONT)
    ax.set_ylabel("success rate", fontsize=FONT)
    legend_right(ax)
    return counts
