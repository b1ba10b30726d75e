"""A self-contained HTML report of a Monte Carlo sweep (:mod:`ebvs_hybrid.analysis.sweep`).

::

    ebvs report results.parquet --out report.html

Sections (every figure is a PNG embedded as base64, so the file stands alone):

1. **Convergence**: success rate per strategy with a 95 % Wilson score interval
   (:func:`wilson_interval`); the basin of attraction: success rate against the size of the
   joint perturbation ``dq_norm_deg`` (binned, per strategy) and a scatter of two perturbation
   components coloured by success; the outcome breakdown per strategy (table and bar chart).
2. **Events**: histograms of ``n_events``, ``off_intervals`` and ``min_inter_event_time``
   per strategy; images saved against classical IBVS, per run
   ``images_processed(ibvs) − images_processed(strategy)`` matched by run (mean, median),
   over all matched runs and over the runs both converged.
3. **Visibility**: the distribution of ``min_border_margin_px`` per strategy and the runs
   that lost a feature (outcome ``feature_left_image``).

Starts the scenario rejected (outcome ``invalid_start``: nothing was simulated) are counted
in the overview and the outcome table but left out of every rate, histogram and difference.
"""

from __future__ import annotations

import base64
import html
import io
import math
import sys
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ebvs_hybrid.analysis.sweep import DQ_COLUMNS, INVALID_START, _atomic, read_results
from ebvs_hybrid.errors import ModelError

__all__ = ["wilson_interval", "build_report", "write_report"]

Z95 = 1.959963984540054  # the 0.975 quantile of the standard normal


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion: ``k`` successes in ``n`` trials.

    ``centre = (p + z²/2n) / (1 + z²/n)``, ``half = z √(p(1−p)/n + z²/4n²) / (1 + z²/n)``
    with ``p = k/n``; the default ``z`` gives a 95 % interval. Unlike the normal (Wald)
    interval it stays inside [0, 1] and is sensible at k = 0 or k = n. ``n = 0`` gives
    ``(nan, nan)``.

    >>> tuple(round(x, 3) for x in wilson_interval(8, 10))
    (0.49, 0.943)
    """
    if n < 0 or k < 0 or k > n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    z2 = z * z
    denom = 1 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / denom
    lo = 0.0 if k == 0 else max(0.0, centre - half)  # exact at the ends (no rounding)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return (lo, hi)


# ------------------------------------------------------------------------- helpers
def _colour(s, k):
    """The strategy's own colour (its plug-in, as in every figure), else matplotlib's k-th."""
    from ebvs_hybrid.report.figures import strategy_style

    return strategy_style(s)[0] or f"C{k % 10}"


def _figure(w=7.0, h=3.6, ncols=1, nrows=1, **kw):
    from matplotlib.figure import Figure

    scale = max(1.0, 12.5 / w)  # at least 1250 px wide at 100 dpi, the proportions kept roughly
    fig = Figure(figsize=(w * scale, h * scale**0.6), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes


def _img(fig, alt: str) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=96)
    data = base64.b64encode(buf.getvalue()).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


def _fmt(x, spec="{:.3g}") -> str:
    if x is None:
        return "–"
    if isinstance(x, float) and not math.isfinite(x):
        return "–"
    if isinstance(x, (int, np.integer)) and not isinstance(x, bool):
        return str(int(x))
    return spec.format(x)


def _table(header: Sequence[str], rows: Sequence[Sequence], cls="") -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows)
    return f'<table class="{cls}"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'


def _finite(values) -> np.ndarray:
    a = np.array([np.nan if v is None else float(v) for v in values], dtype=float)
    return a[np.isfinite(a)]


def _summary(a: np.ndarray) -> list[str]:
    if a.size == 0:
        return ["0", "–", "–", "–", "–"]
    return [str(a.size), _fmt(float(a.mean())), _fmt(float(np.median(a))), _fmt(float(a.min())), _fmt(float(a.max()))]


def _hist_panel(ax, data_by_strategy: dict, strategies, title, xlabel, integer=False, clip_below=None):
    """Step histograms, one per strategy (line styles differ so equal ones stay visible).
    ``clip_below``: values under it are piled into the lowest bin, and the count is noted."""
    arrays = [data_by_strategy[s] for s in strategies]
    if clip_below is not None:
        n_clip = sum(int((a < clip_below).sum()) for a in arrays)
        if n_clip:
            arrays = [np.maximum(a, clip_below) for a in arrays]
            title = f"{title} ({n_clip} value(s) < {clip_below:g} shown at {clip_below:g})"
    allv = np.concatenate([a for a in arrays if a.size] or [np.zeros(0)])
    if allv.size == 0:
        ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
    else:
        lo, hi = float(allv.min()), float(allv.max())
        if integer:
            bins = np.arange(math.floor(lo), math.floor(hi) + 2) - 0.5
            if bins.size > 60:
                bins = 40
        else:
            bins = np.linspace(lo, hi if hi > lo else lo + 1.0, 25)
        for k, (s, a) in enumerate(zip(strategies, arrays)):
            if a.size:
                ax.hist(
                    a,
                    bins=bins,
                    histtype="step",
                    linewidth=2.4 - 0.5 * (k % 3),
                    linestyle=("-", "--", ":")[k % 3],
                    color=_colour(s, k),
                    label=f"{s} (n={a.size})",
                )
        ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("runs")


# ---------------------------------------------------------------------------- report
def build_report(
    rows: Sequence[dict],
    title: str = "Sweep report",
    source: str = "",
    components: tuple[str, str] | None = None,
    bins: int = 8,
) -> str:
    """The report as one HTML string. ``components``: the two perturbation columns of the
    basin scatter (default: the two components whose magnitude differs most between
    converged and failed runs, over all strategies; ``dq1_deg, dq2_deg`` when that cannot
    be told)."""
    if not rows:
        raise ModelError("results", source or "rows", "a sweep file with at least one row")
    strategies = list(dict.fromkeys(r["strategy"] for r in rows))
    runs = sorted({r["run"] for r in rows})
    by = {s: [r for r in rows if r["strategy"] == s] for s in strategies}
    valid = {s: [r for r in by[s] if r["outcome"] != INVALID_START] for s in strategies}
    invalid_runs = sorted({r["run"] for r in rows if r["outcome"] == INVALID_START})
    parts: list[str] = []
    add = parts.append

    # ----------------------------------------------------------------- overview
    add(f"<h1>{html.escape(title)}</h1>")
    add(
        "<p>"
        + (f"Source: <code>{html.escape(source)}</code>. " if source else "")
        + f"{len(runs)} perturbed starts × {len(strategies)} strategies ({', '.join(map(html.escape, strategies))}), "
        f"{len(rows)} rows. {len(invalid_runs)} start(s) were rejected by the scenario "
        f"(<code>{INVALID_START}</code>: a joint outside its limits or the target not wholly in the image); "
        "they appear in the outcome table but not in any rate, histogram or difference below.</p>"
    )

    # --------------------------------------------------------------- convergence
    add('<h2 id="convergence">1. Convergence</h2>')
    add('<h3 id="success-rate">Success rate (95 % Wilson interval)</h3>')
    trows, rates = [], {}
    for s in strategies:
        n = len(valid[s])
        k = sum(1 for r in valid[s] if r["converged"])
        lo, hi = wilson_interval(k, n)
        rates[s] = (k, n, lo, hi)
        tconv = _finite(r["t_converge"] for r in valid[s] if r["converged"])
        trows.append(
            [
                s,
                n,
                k,
                _fmt(k / n if n else math.nan, "{:.1%}"),
                f"[{_fmt(lo, '{:.1%}')}, {_fmt(hi, '{:.1%}')}]",
                _fmt(float(np.median(tconv)) if tconv.size else math.nan, "{:.2f}"),
            ]
        )
    add(
        _table(
            ["strategy", "valid runs", "converged", "success rate", "95 % CI (Wilson)", "median t_converge [s]"], trows
        )
    )
    fig, ax = _figure(5.5, 3.0)
    ax = ax[0, 0]
    for k, s in enumerate(strategies):
        kk, n, lo, hi = rates[s]
        if n:
            p = kk / n
            ax.bar(k, p, color=_colour(s, k), alpha=0.75)
            ax.errorbar(k, p, yerr=[[p - lo], [hi - p]], color="k", capsize=6)
    ax.set_xticks(range(len(strategies)), strategies)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate")
    ax.set_title("Success rate per strategy, 95 % Wilson interval", fontsize=10)
    add(_img(fig, "success rate per strategy"))

    # basin: success vs |dq|
    add('<h3 id="basin">Basin of attraction</h3>')
    norms = _finite(r["dq_norm_deg"] for s in strategies for r in valid[s])
    fig, axs = _figure(7.0, 3.4)
    ax = axs[0, 0]
    brows = []
    if norms.size:
        edges = np.unique(np.quantile(norms, np.linspace(0, 1, bins + 1)))
        if edges.size < 2:
            edges = np.array([norms.min(), norms.min() + 1e-9])
        centres = 0.5 * (edges[:-1] + edges[1:])
        for k, s in enumerate(strategies):
            x = np.array([r["dq_norm_deg"] for r in valid[s]], dtype=float)
            ok = np.array([bool(r["converged"]) for r in valid[s]])
            idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, edges.size - 2)
            p, lo, hi = [], [], []
            for b in range(edges.size - 1):
                sel = idx == b
                n, kk = int(sel.sum()), int(ok[sel].sum())
                l, h = wilson_interval(kk, n)
                p.append(kk / n if n else np.nan)
                lo.append(l)
                hi.append(h)
                brows.append(
                    (s, f"{edges[b]:.2f}–{edges[b + 1]:.2f}", n, kk, _fmt(kk / n if n else math.nan, "{:.0%}"))
                )
            c = _colour(s, k)
            ax.plot(centres, p, "o-", color=c, label=s)
            ax.fill_between(centres, lo, hi, color=c, alpha=0.12)
        ax.legend(fontsize=8)
    ax.set_ylim(-0.02, 1.05)
    ax.set_xlabel("‖dq‖ [deg] (bins of equal count)")
    ax.set_ylabel("success rate")
    ax.set_title("Success rate against the perturbation size (band: 95 % Wilson)", fontsize=10)
    add(_img(fig, "success rate against perturbation size"))
    add(
        "<details><summary>Binned counts</summary>"
        + _table(["strategy", "‖dq‖ bin [deg]", "valid runs", "converged", "rate"], brows)
        + "</details>"
    )

    cx, cy = components or _pick_components(rows)
    fig, axs = _figure(3.2 * len(strategies) + 0.4, 3.4, ncols=len(strategies), sharex=True, sharey=True)
    for k, s in enumerate(strategies):
        ax = axs[0, k]
        for label, sel, style in (
            ("converged", lambda r: r["outcome"] != INVALID_START and r["converged"], dict(c="#2ca02c", marker="o")),
            ("failed", lambda r: r["outcome"] != INVALID_START and not r["converged"], dict(c="#d62728", marker="o")),
            ("invalid start", lambda r: r["outcome"] == INVALID_START, dict(c="0.6", marker="x")),
        ):
            pts = [(r[cx], r[cy]) for r in by[s] if sel(r)]
            if pts:
                a = np.array(pts, dtype=float)
                ax.scatter(a[:, 0], a[:, 1], s=14, label=f"{label} ({len(pts)})", alpha=0.8, **style)
        ax.set_title(s, fontsize=10)
        ax.set_xlabel(cx)
        if k == 0:
            ax.set_ylabel(cy)
        ax.legend(fontsize=7)
    add(f"<p>Two components of the perturbation, <code>{cx}</code> and <code>{cy}</code>, coloured by success.</p>")
    add(_img(fig, "perturbation scatter coloured by success"))

    # outcomes
    add('<h3 id="outcomes">Outcomes</h3>')
    outcomes = list(
        dict.fromkeys(
            ["converged"]
            + sorted({r["outcome"] for r in rows} - {"converged", INVALID_START})
            + ([INVALID_START] if invalid_runs else [])
        )
    )
    counts = {s: Counter(r["outcome"] for r in by[s]) for s in strategies}
    add(
        _table(
            ["strategy"] + outcomes + ["total"],
            [[s] + [counts[s].get(o, 0) for o in outcomes] + [len(by[s])] for s in strategies],
            cls="outcomes",
        )
    )
    fig, axs = _figure(7.0, 3.4)
    ax = axs[0, 0]
    width = 0.8 / max(1, len(strategies))
    for k, s in enumerate(strategies):
        ax.bar(
            np.arange(len(outcomes)) + (k - (len(strategies) - 1) / 2) * width,
            [counts[s].get(o, 0) for o in outcomes],
            width,
            color=_colour(s, k),
            label=s,
        )
    ax.set_xticks(range(len(outcomes)), outcomes, rotation=25, ha="right", fontsize=8)
    ax.set_ylabel("runs")
    ax.legend(fontsize=8)
    ax.set_title("Outcomes per strategy", fontsize=10)
    add(_img(fig, "outcomes per strategy"))

    # -------------------------------------------------------------------- events
    add('<h2 id="events">2. Events</h2>')
    cols = [
        ("n_events", "events per run", True),
        ("off_intervals", "OFF intervals per run", True),
        ("min_inter_event_time", "minimum inter-event time [s]", False),
    ]
    data = {c: {s: _finite(r[c] for r in valid[s]) for s in strategies} for c, _, _ in cols}
    fig, axs = _figure(12.0, 3.4, ncols=3)
    for j, (c, label, integer) in enumerate(cols):
        _hist_panel(axs[0, j], data[c], strategies, c, label, integer)
    add(_img(fig, "histograms of event counts"))
    srows = [[c, s] + _summary(data[c][s]) for c, _, _ in cols for s in strategies]
    add(_table(["metric", "strategy", "n", "mean", "median", "min", "max"], srows))
    add("<p><code>min_inter_event_time</code> is defined only for runs with at least two events.</p>")

    add('<h3 id="images-saved">Images saved against classical IBVS</h3>')
    if "ibvs" not in strategies:
        add("<p>No <code>ibvs</code> rows in this sweep: nothing to compare with.</p>")
    else:
        ib = {r["run"]: r for r in valid["ibvs"]}
        others = [s for s in strategies if s != "ibvs"]
        irows, diffs = [], {}
        for s in others:
            pairs = [
                (ib[r["run"]], r)
                for r in valid[s]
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
            diffs[s] = d_conv
            irows.append([s, "all matched runs"] + _summary(d_all)[:3] + ["–"])
            irows.append(
                [s, "both converged"]
                + _summary(d_conv)[:3]
                + [_fmt(float(np.median(frac)), "{:.1%}") if frac.size else "–"]
            )
        add(
            "<p>Per run, <code>images_processed(ibvs) − images_processed(strategy)</code>, matched by run "
            "(positive: the strategy took fewer images from the camera). Runs that fail stop early and "
            "process few images, so the comparison over runs where both converged is the fair one.</p>"
        )
        add(_table(["strategy", "runs", "n", "mean saved", "median saved", "median saved / ibvs images"], irows))
        if others:
            fig, axs = _figure(6.0, 3.2)
            _hist_panel(axs[0, 0], diffs, others, "images saved vs ibvs (both converged)", "images", integer=True)
            add(_img(fig, "images saved against ibvs"))

    # ---------------------------------------------------------------- visibility
    add('<h2 id="visibility">3. Visibility</h2>')
    margins = {s: _finite(r["min_border_margin_px"] for r in valid[s]) for s in strategies}
    add(
        "<p>Per run, <code>min_border_margin_px</code>: the smallest distance of any feature to the image "
        "border over the run (≤ 0: a feature reached or left the border).</p>"
    )
    fig, axs = _figure(10.0, 3.4, ncols=2)
    _hist_panel(
        axs[0, 0],
        margins,
        strategies,
        "min_border_margin_px",
        "minimum margin to the image border [px]",
        clip_below=-50.0,
    )
    ax = axs[0, 1]
    present = [s for s in strategies if margins[s].size]
    if present:
        ax.boxplot([margins[s] for s in present], tick_labels=present)
    ax.axhline(0, color="k", linewidth=0.8, linestyle=":")
    if present and min(float(margins[s].min()) for s in present) < -50:
        ax.set_yscale("symlog", linthresh=50.0)
    ax.set_ylabel("px")
    ax.set_title("min_border_margin_px (≤ 0: a feature left the image)", fontsize=10)
    add(_img(fig, "distribution of the minimum border margin"))
    add(_table(["strategy", "n", "mean", "median", "min", "max"], [[s] + _summary(margins[s]) for s in strategies]))
    lost = {s: sorted(r["run"] for r in by[s] if r["outcome"] == "feature_left_image") for s in strategies}
    add('<h3 id="lost-features">Runs that lost a feature</h3>')
    lrows = []
    for s in strategies:
        ids = lost[s]
        shown = ", ".join(map(str, ids[:60])) + (f", … ({len(ids) - 60} more)" if len(ids) > 60 else "")
        lrows.append([s, len(ids), shown or "–"])
    add(_table(["strategy", "runs with feature_left_image", "run ids"], lrows, cls="lost"))
    _specs_section(add, valid, strategies)

    css = (
        "body{font-family:system-ui,sans-serif;max-width:1250px;margin:2em auto;padding:0 1em;color:#222}"
        "table{border-collapse:collapse;margin:0.6em 0}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}"
        "th{background:#f3f3f3}td:first-child{text-align:left}img{max-width:100%;display:block;margin:0.5em 0}"
        "code{background:#f5f5f5;padding:0 3px}"
    )
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{css}</style></head><body>\n"
        + "\n".join(parts)
        + "\n</body></html>\n"
    )


def _specs_section(add, valid: dict, strategies: list):
    """Section 4: the built-in specs' robustness over the sweep (``robustness_<name>``)."""
    from ebvs_hybrid.analysis.specs import BUILTIN_NAMES

    add('<h2 id="specs">4. Specifications</h2>')
    add(
        "<p>Per run, the STL robustness ρ of each built-in spec on the run's arc (rtamt; "
        "<code>ebvs check</code> gives the formulas): ρ ≥ 0 satisfied, ρ &lt; 0 violated, |ρ| how far from the "
        "boundary (px for visible and converges, s for off_bounded, m for in_front). The least robust run is the "
        "one to replay, or to start <code>ebvs falsify</code> from.</p>"
    )
    srows = []
    for name in BUILTIN_NAMES:
        col = f"robustness_{name}"
        for st in strategies:
            pairs = [(float(r[col]), r["run"]) for r in valid[st] if r.get(col) is not None and np.isfinite(r[col])]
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
                    _fmt(float(np.mean(rho >= 0)), "{:.1%}"),
                    _fmt(float(np.median(rho))),
                    _fmt(worst[0]),
                    worst[1],
                ]
            )
    add(_table(["spec", "strategy", "n", "satisfied", "median ρ", "min ρ", "least robust run"], srows, cls="specs"))


def _pick_components(rows) -> tuple[str, str]:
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


def write_report(results_path, out_path, title: str | None = None, progress: bool = False) -> Path:
    """Read a sweep file and write its HTML report atomically; returns the output path.
    ``progress``: say on stderr what is being done (reading, building the figures)."""
    out = Path(out_path)
    if out.suffix.lower() not in (".html", ".htm"):
        raise ModelError("out", str(out_path), "a file name ending in .html")
    if out.exists() and out.is_dir():
        raise ModelError("out", str(out_path), "a file (it is a directory)")
    from tqdm import tqdm

    rows = read_results(results_path)
    with tqdm(
        total=1,
        desc=f"report: {len(rows)} rows, building the figures",
        disable=not progress,
        file=sys.stderr,
        leave=False,
        bar_format="{desc} [{elapsed}]",
    ) as bar:
        text = build_report(rows, title=title or f"Sweep report: {Path(results_path).name}", source=str(results_path))
        bar.update()

    def write(tmp):
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)

    _atomic(out, write)
    return out
