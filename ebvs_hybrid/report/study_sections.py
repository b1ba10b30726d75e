"""The sections of the sweep page (:mod:`ebvs_hybrid.report.study`), each a list of HTML parts.

Every function takes the rows already grouped per strategy (``by``: all rows; ``valid``: the
rows whose start the scenario accepted) and returns the section's headings, tables and
embedded figures (:mod:`ebvs_hybrid.report.study_plots`). Nothing here reads or writes a file.

Example
-------
>>> row = dict(strategy="hold", run=0, outcome="converged", converged=True, t_converge=1.0)
>>> "100.0%" in "".join(success_rate({"hold": [row]}, ["hold"]))
True
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np

from ebvs_hybrid.analysis.sweep import DQ_COLUMNS, INVALID_START
from ebvs_hybrid.report.figures import plain
from ebvs_hybrid.report.html import fmt, img_html, text_table
from ebvs_hybrid.report.stats import wilson_interval
from ebvs_hybrid.report.study_plots import (
    CONVERGED_COLOUR,
    FAILED_COLOUR,
    FONT,
    INVALID_COLOUR,
    basin_panel,
    colour,
    figure,
    grid_figure,
    hist_panel,
    legend_columns,
    legend_right,
    upright,
)

__all__ = [
    "finite",
    "summary",
    "success_rate",
    "basin",
    "scatter",
    "outcomes",
    "events",
    "images_saved",
    "visibility",
    "specs",
    "pick_components",
]


def finite(values) -> np.ndarray:
    """The finite values as a float array (None and NaN dropped)."""
    a = np.array([np.nan if v is None else float(v) for v in values], dtype=float)
    return a[np.isfinite(a)]


def summary(a: np.ndarray) -> list[str]:
    """``n, mean, median, min, max`` as cells."""
    if a.size == 0:
        return ["0", "–", "–", "–", "–"]
    return [str(a.size), fmt(float(a.mean())), fmt(float(np.median(a))), fmt(float(a.min())), fmt(float(a.max()))]


def success_rate(valid: dict, strategies) -> list[str]:
    """The success rate per strategy with its 95 % Wilson interval: a table and a bar chart."""
    parts = ['<h3 id="success-rate">Success rate (95 % Wilson interval)</h3>']
    trows, rates = [], {}
    for s in strategies:
        n = len(valid[s])
        k = sum(1 for r in valid[s] if r["converged"])
        lo, hi = wilson_interval(k, n)
        rates[s] = (k, n, lo, hi)
        tconv = finite(r["t_converge"] for r in valid[s] if r["converged"])
        trows.append(
            [
                s,
                n,
                k,
                fmt(k / n if n else math.nan, "{:.1%}"),
                f"[{fmt(lo, '{:.1%}')}, {fmt(hi, '{:.1%}')}]",
                fmt(float(np.median(tconv)) if tconv.size else math.nan, "{:.2f}"),
            ]
        )
    head = ["strategy", "valid runs", "converged", "success rate", "95 % CI (Wilson)", "median t_converge [s]"]
    parts.append(text_table(head, trows))
    fig, ax = figure(5.5, 3.0)
    ax = ax[0, 0]
    for k, s in enumerate(strategies):
        kk, n, lo, hi = rates[s]
        if n:
            p = kk / n
            ax.bar(k, p, color=colour(s, k), alpha=0.75)
            ax.errorbar(k, p, yerr=[[p - lo], [hi - p]], color="k", capsize=6)
    ax.set_xticks(range(len(strategies)), [plain(s) for s in strategies], fontsize=FONT)
    upright(ax, len(strategies))
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate", fontsize=FONT)
    ax.set_title("Success rate per strategy, 95 % Wilson interval", fontsize=FONT)
    parts.append(img_html(fig, "success rate per strategy"))
    return parts


def basin(valid: dict, strategies, bins: int) -> list[str]:
    """Success rate against the size of the perturbation, in bins of equal count."""
    parts = ['<h3 id="basin">Basin of attraction</h3>']
    norms = finite(r["dq_norm_deg"] for s in strategies for r in valid[s])
    fig, axs = figure(7.0, 3.4, legend=len(strategies))
    ax = axs[0, 0]
    brows = []
    if norms.size:
        edges = np.unique(np.quantile(norms, np.linspace(0, 1, bins + 1)))
        if edges.size < 2:
            edges = np.array([norms.min(), norms.min() + 1e-9])
        data = {
            s: (
                np.array([r["dq_norm_deg"] for r in valid[s]], dtype=float),
                np.array([bool(r["converged"]) for r in valid[s]]),
            )
            for s in strategies
        }
        for s, b, n, kk in basin_panel(ax, edges, data, strategies):
            brows.append((s, f"{edges[b]:.2f}–{edges[b + 1]:.2f}", n, kk, fmt(kk / n if n else math.nan, "{:.0%}")))
    ax.set_title("Success rate against the perturbation size (bars: 95 % Wilson interval)", fontsize=FONT)
    parts.append(img_html(fig, "success rate against perturbation size"))
    parts.append(
        "<details><summary>Binned counts</summary>"
        + text_table(["strategy", "‖dq‖ bin [deg]", "valid runs", "converged", "rate"], brows)
        + "</details>"
    )
    return parts


SCATTER_COLUMNS = 6  # panels per row of the scatter: more strategies wrap onto further rows


def _limits(values: np.ndarray) -> tuple[float, float]:
    """Common axis limits of every panel (the data's range, padded by 5 %)."""
    v = values[np.isfinite(values)]
    if v.size == 0:
        return (-1.0, 1.0)
    lo, hi = float(v.min()), float(v.max())
    pad = 0.05 * (hi - lo) if hi > lo else 1.0
    return (lo - pad, hi + pad)


def scatter(rows, by: dict, strategies, components) -> list[str]:
    """Two perturbation components, one panel per strategy (rows of :data:`SCATTER_COLUMNS`),
    coloured by success. The panels get the same limits, set once: shared axes would make
    every autoscale visit all S panels (S² work); fixed margins, no layout engine
    (:func:`~ebvs_hybrid.report.study_plots.grid_figure`)."""
    cx, cy = components or pick_components(rows)
    ncols = max(1, min(len(strategies), SCATTER_COLUMNS))
    nrows = -(-len(strategies) // ncols)
    fig, axs = grid_figure(ncols, nrows)
    xlim = _limits(np.array([r[cx] for r in rows], dtype=float))
    ylim = _limits(np.array([r[cy] for r in rows], dtype=float))
    kinds = (
        ("converged", lambda r: r["outcome"] != INVALID_START and r["converged"], dict(c=CONVERGED_COLOUR, marker="o")),
        ("failed", lambda r: r["outcome"] != INVALID_START and not r["converged"], dict(c=FAILED_COLOUR, marker="o")),
        ("invalid start", lambda r: r["outcome"] == INVALID_START, dict(c=INVALID_COLOUR, marker="x")),
    )
    legend: dict = {}
    for ax in axs.flat[len(strategies) :]:
        ax.set_visible(False)
    for k, s in enumerate(strategies):
        ax = axs.flat[k]
        counts = []
        for label, sel, st in kinds:
            pts = [(r[cx], r[cy]) for r in by[s] if sel(r)]
            if pts:
                a = np.array(pts, dtype=float)
                legend[label] = ax.scatter(a[:, 0], a[:, 1], s=18, alpha=0.8, **st)
                counts.append(f"{len(pts)} {label}")
        ax.set(xlim=xlim, ylim=ylim, autoscale_on=False)
        ax.set_title(f"{plain(s)}\n{', '.join(counts)}", fontsize=FONT - 1)
        ax.set_xlabel(cx, fontsize=FONT)
        if k % ncols == 0:
            ax.set_ylabel(cy, fontsize=FONT)
    if legend:  # one legend for every panel, above them
        fig.legend(list(legend.values()), list(legend), loc="upper center", ncols=len(legend), fontsize=FONT)
    return [
        f"<p>Two components of the perturbation, <code>{cx}</code> and <code>{cy}</code>, coloured by success.</p>",
        img_html(fig, "perturbation scatter coloured by success"),
    ]


def outcomes(rows, by: dict, strategies, invalid_runs) -> list[str]:
    """The outcome breakdown per strategy: a table and a grouped bar chart."""
    names = list(
        dict.fromkeys(
            ["converged"]
            + sorted({r["outcome"] for r in rows} - {"converged", INVALID_START})
            + ([INVALID_START] if invalid_runs else [])
        )
    )
    counts = {s: Counter(r["outcome"] for r in by[s]) for s in strategies}
    parts = [
        '<h3 id="outcomes">Outcomes</h3>',
        text_table(
            ["strategy"] + names + ["total"],
            [[s] + [counts[s].get(o, 0) for o in names] + [len(by[s])] for s in strategies],
            cls="outcomes",
        ),
    ]
    fig, axs = figure(7.0, 3.4, legend=len(strategies))
    ax = axs[0, 0]
    width = 0.8 / max(1, len(strategies))
    for k, s in enumerate(strategies):
        x = np.arange(len(names)) + (k - (len(strategies) - 1) / 2) * width
        ax.bar(x, [counts[s].get(o, 0) for o in names], width, color=colour(s, k), label=plain(s))
    ax.set_xticks(range(len(names)), names, rotation=20, ha="right", fontsize=FONT - 1)
    ax.set_ylabel("runs", fontsize=FONT)
    legend_right(ax)
    ax.set_title("Outcomes per strategy", fontsize=FONT)
    parts.append(img_html(fig, "outcomes per strategy"))
    return parts


EVENT_COLUMNS = (
    ("n_events", "events per run", True),
    ("off_intervals", "OFF intervals per run", True),
    ("min_inter_event_time", "minimum inter-event time [s]", False),
)


def events(valid: dict, strategies) -> list[str]:
    """Histograms of the event counts, OFF spans and minimum inter-event times."""
    data = {c: {s: finite(r[c] for r in valid[s]) for s in strategies} for c, _, _ in EVENT_COLUMNS}
    fig, axs = figure(12.0, 3.6, ncols=3, legend=len(strategies))
    for j, (c, label, integer) in enumerate(EVENT_COLUMNS):
        hist_panel(axs[0, j], data[c], strategies, c, label, integer, legend=False)
    legend_right(axs[0, -1])
    srows = [[c, s] + summary(data[c][s]) for c, _, _ in EVENT_COLUMNS for s in strategies]
    return [
        '<h2 id="events">2. Events</h2>',
        img_html(fig, "histograms of event counts"),
        text_table(["metric", "strategy", "n", "mean", "median", "min", "max"], srows),
        "<p><code>min_inter_event_time</code> is defined only for runs with at least two events.</p>",
    ]


def _saved_rows(ib: dict, rows) -> tuple[list, np.ndarray]:
    """The table rows and the per-run savings (both converged) of one strategy against ibvs."""
    pairs = [
        (ib[r["run"]], r)
        for r in rows
        if r["run"] in ib and ib[r["run"]]["images_processed"] is not None and r["images_processed"] is not None
    ]
    d_all = np.array([a["images_processed"] - b["images_processed"] for a, b in pairs], dtype=float)
    both = [(a, b) for a, b in pairs if a["converged"] and b["converged"]]
    d_conv = np.array([a["images_processed"] - b["images_processed"] for a, b in both], dtype=float)
    frac = np.array(
        [
            (a["images_processed"] - b["images_processed"]) / a["images_processed"]
            for a, b in both
            if a["images_processed"] > 0
        ],
        dtype=float,
    )
    med = fmt(float(np.median(frac)), "{:.1%}") if frac.size else "–"
    return [["all matched runs"] + summary(d_all)[:3] + ["–"], ["both converged"] + summary(d_conv)[:3] + [med]], d_conv


def images_saved(valid: dict, strategies) -> list[str]:
    """Images saved against classical IBVS, matched by run."""
    parts = ['<h3 id="images-saved">Images saved against classical IBVS</h3>']
    if "ibvs" not in strategies:
        return parts + ["<p>No <code>ibvs</code> rows in this sweep: nothing to compare with.</p>"]
    ib = {r["run"]: r for r in valid["ibvs"]}
    others = [s for s in strategies if s != "ibvs"]
    irows, diffs = [], {}
    for s in others:
        table, diffs[s] = _saved_rows(ib, valid[s])
        irows += [[s] + row for row in table]
    parts.append(
        "<p>Per run, <code>images_processed(ibvs) − images_processed(strategy)</code>, matched by run "
        "(positive: the strategy took fewer images from the camera). Runs that fail stop early and "
        "process few images, so the comparison over runs where both converged is the fair one.</p>"
    )
    parts.append(
        text_table(["strategy", "runs", "n", "mean saved", "median saved", "median saved / ibvs images"], irows)
    )
    if others:
        fig, axs = figure(6.0, 3.2, legend=len(others))
        hist_panel(axs[0, 0], diffs, others, "images saved vs ibvs (both converged)", "images", True, legend=False)
        legend_right(axs[0, 0])
        parts.append(img_html(fig, "images saved against ibvs"))
    return parts


def visibility(valid: dict, by: dict, strategies) -> list[str]:
    """The smallest border margin per run: histogram, box plot, table and the runs that lost a feature."""
    margins = {s: finite(r["min_border_margin_px"] for r in valid[s]) for s in strategies}
    parts = [
        '<h2 id="visibility">3. Visibility</h2>',
        "<p>Per run, <code>min_border_margin_px</code>: the smallest distance of any feature to the image "
        "border over the run (≤ 0: a feature reached or left the border).</p>",
    ]
    fig, axs = figure(10.0, 3.6, ncols=2, legend=len(strategies))
    label = "minimum margin to the image border [px]"
    hist_panel(axs[0, 0], margins, strategies, "min_border_margin_px", label, clip_below=-50.0, legend=False)
    ax = axs[0, 1]
    present = [s for s in strategies if margins[s].size]
    if present:
        ax.boxplot([margins[s] for s in present], tick_labels=[plain(s) for s in present])
        upright(ax, len(present))
    ax.axhline(0, color="k", linewidth=0.8, linestyle=":")
    if present and min(float(margins[s].min()) for s in present) < -50:
        ax.set_yscale("symlog", linthresh=50.0)
    ax.set_ylabel("px", fontsize=FONT)
    ax.set_title("min_border_margin_px (≤ 0: a feature left the image)", fontsize=FONT)
    handles, labels = axs[0, 0].get_legend_handles_labels()
    if handles:  # one legend for both panels, right of them (the histogram's data fill its axes)
        fig.legend(handles, labels, loc="outside right upper", fontsize=FONT - 1, ncols=legend_columns(len(handles)))
    parts.append(img_html(fig, "distribution of the minimum border margin"))
    parts.append(
        text_table(["strategy", "n", "mean", "median", "min", "max"], [[s] + summary(margins[s]) for s in strategies])
    )
    lost = {s: sorted(r["run"] for r in by[s] if r["outcome"] == "feature_left_image") for s in strategies}
    lrows = []
    for s in strategies:
        ids = lost[s]
        shown = ", ".join(map(str, ids[:60])) + (f", … ({len(ids) - 60} more)" if len(ids) > 60 else "")
        lrows.append([s, len(ids), shown or "–"])
    parts.append('<h3 id="lost-features">Runs that lost a feature</h3>')
    parts.append(text_table(["strategy", "runs with feature_left_image", "run ids"], lrows, cls="lost"))
    return parts


SPEC_UNITS = {"visible": "px", "converges": "px", "off_bounded": "s", "in_front": "m"}


def _robustness(valid: dict, strategies, name: str) -> dict:
    """Per strategy, the finite ``robustness_<name>`` values and their runs."""
    col = f"robustness_{name}"
    out = {}
    for st in strategies:
        pairs = [(float(r[col]), r["run"]) for r in valid[st] if r.get(col) is not None and np.isfinite(r[col])]
        out[st] = pairs
    return out


def _specs_figure(data: dict, strategies) -> str:
    """One panel per spec: each strategy's ρ over the runs as a box (colour of the strategy)
    with the runs as dots, the line ρ = 0 (below it: violated)."""
    names = [n for n in data if any(data[n][s] for s in strategies)]
    fig, axs = figure(3.0 * len(names) + 0.5, 3.6, ncols=len(names))
    rng = np.random.default_rng(0)  # the dots' horizontal jitter only
    rank = {s: k for k, s in enumerate(strategies)}
    for ax, name in zip(axs[0], names):
        present = [s for s in strategies if data[name][s]]
        values = [np.array([p[0] for p in data[name][s]]) for s in present]
        hi = max(float(v.max()) for v in values)
        lo = min(float(v.min()) for v in values)
        # A few deep violations would flatten the rest: values below the floor sit on it, counted.
        floor = -max(2.0 * abs(hi), 1e-9) if lo < -20 * max(abs(hi), 1e-9) else -math.inf
        shown = [np.maximum(v, floor) for v in values]
        box = ax.boxplot(
            shown, tick_labels=[plain(s) for s in present], patch_artist=True, showfliers=False, widths=0.6
        )
        xs, ys, cs, deep_all = [], [], [], []
        for k, (patch, s) in enumerate(zip(box["boxes"], present)):
            c = colour(s, rank[s])
            patch.set(facecolor=c, alpha=0.35)
            xs.append(k + 1 + rng.uniform(-0.18, 0.18, values[k].size))
            ys.append(shown[k])
            cs += [c] * values[k].size
            deep = values[k] < floor
            deep_all.append(deep)
            if deep.any():
                ax.annotate(
                    f"{int(deep.sum())} below,\nmin {float(values[k].min()):.3g}",
                    (k + 1, floor),
                    xytext=(0, 6),
                    textcoords="offset points",
                    ha="center",
                    va="bottom",
                    fontsize=FONT - 3,
                )
        # One scatter per panel and marker (not per strategy: each call autoscales the axes).
        x, y, d, col = np.concatenate(xs), np.concatenate(ys), np.concatenate(deep_all), np.array(cs, dtype=object)
        ax.scatter(x[~d], y[~d], s=10, c=list(col[~d]), zorder=3)
        if d.any():
            ax.scatter(x[d], y[d], s=30, c=list(col[d]), marker="v", zorder=3)
        ax.axhline(0.0, color="k", lw=0.9, ls="--")
        ax.set_title(f"{name} [{SPEC_UNITS.get(name, '')}]", fontsize=FONT)
        ax.tick_params(axis="x", labelrotation=30, labelsize=FONT - 2)
    axs[0, 0].set_ylabel("robustness ρ (< 0: violated)", fontsize=FONT)
    return img_html(fig, "robustness of each spec per strategy")


def specs(valid: dict, strategies) -> list[str]:
    """Section 4: the built-in specs' robustness over the sweep (``robustness_<name>``)."""
    from ebvs_hybrid.scenario.spec_grammar import BUILTIN_NAMES

    parts = ['<h2 id="specs">4. Specifications</h2>']
    data = {name: _robustness(valid, strategies, name) for name in BUILTIN_NAMES}
    if not any(data[n][s] for n in data for s in strategies):
        return parts + [
            "<p>This sweep has no robustness values: it was run without <code>--specs</code> "
            "(<code>ebvs sweep … --specs</code> monitors every valid run's arc with rtamt and fills the "
            "<code>robustness_&lt;spec&gt;</code> columns).</p>"
        ]
    parts.append(
        "<p>Per run, the STL robustness ρ of each built-in spec on the run's arc (rtamt; "
        "<code>ebvs check</code> gives the formulas): ρ ≥ 0 satisfied, ρ &lt; 0 violated, |ρ| how far from the "
        "boundary (px for visible and converges, s for off_bounded, m for in_front). The least robust run is the "
        "one to replay, or to start <code>ebvs falsify</code> from.</p>"
    )
    parts.append(_specs_figure(data, strategies))
    srows = []
    for name in BUILTIN_NAMES:
        for st in strategies:
            pairs = data[name][st]
            if not pairs:
                srows.append([name, st, 0, "–", "–", "–", "–"])
                continue
            rho = np.array([p[0] for p in pairs])
            worst = min(pairs)
            srows.append(
                [
                    name,
                    st,
                    rho.size,
                    fmt(float(np.mean(rho >= 0)), "{:.1%}"),
                    fmt(float(np.median(rho))),
                    fmt(worst[0]),
                    worst[1],
                ]
            )
    head = ["spec", "strategy", "n", "satisfied", "median ρ", "min ρ", "least robust run"]
    parts.append(text_table(head, srows, cls="specs"))
    return parts


def pick_components(rows) -> tuple[str, str]:
    """The two perturbation components whose mean |dq| differs most between converged and
    failed runs (pooled over strategies); ``dq1_deg, dq2_deg`` when there is no contrast."""
    ok = [r for r in rows if r["outcome"] != INVALID_START and r["converged"]]
    bad = [r for r in rows if r["outcome"] != INVALID_START and not r["converged"]]
    if not ok or not bad:
        return (DQ_COLUMNS[0], DQ_COLUMNS[1])
    score = []
    for c in DQ_COLUMNS:
        a = np.abs([r[c] for r in ok])
        b = np.abs([r[c] for r in bad])
        spread = np.std(np.concatenate([a, b])) or 1.0
        score.append(abs(b.mean() - a.mean()) / spread)
    best = sorted(np.argsort(score)[::-1][:2])
    return (DQ_COLUMNS[best[0]], DQ_COLUMNS[best[1]])
