"""The tables of the paper page (:mod:`ebvs_hybrid.report.paper_page`), as HTML strings.

Every function reads results or rows and returns HTML; nothing here runs a simulation or
writes a file. Row classes (``strategy-<name>``, ``condition-<σ>-<δ>``) let tests and
readers find a row.

Example
-------
>>> rate_cell(3, 4)
'3/4 (75 %, 95 % CI 30–95 %)'
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np

from ebvs_hybrid.analysis.dataload import data_load
from ebvs_hybrid.hybrid.metrics import off_spans
from ebvs_hybrid.report.html import escape, html_table, num
from ebvs_hybrid.report.stats import median, prediction_error, wilson_interval

__all__ = [
    "results_table",
    "comparison_table",
    "sweep_table",
    "robustness_tables",
    "moving_table",
    "off_list",
    "rate_cell",
    "COMPARISON_HEAD",
    "MOVING_HEAD",
]

MB = 1e6  # bytes


def _event_list(result) -> str:
    if not result.events:
        return "none"
    return "<br>".join(
        f"E{n}: t={e.t:.3f} s, feature {e.feature}, {e.region}, {e.direction}"
        for n, e in enumerate(result.events, start=1)
    )


def off_list(result) -> str:
    """The number of OFF spans, then each ``[start, end] s mode`` on its own line (the first
    :data:`SHOWN_SPANS` of them: a trigger rule's spans between images would fill a page)."""
    spans = off_spans(result.t, result.mode)
    if not spans:
        return "0"
    items = "<br>".join(f"[{a:.3f}, {b:.3f}] s {escape(m)}" for a, b, m in spans[:SHOWN_SPANS])
    more = len(spans) - SHOWN_SPANS
    rest = f"<br>… and {more} more ({sum(b - a for a, b, _ in spans):.2f} s OFF in all)" if more > 0 else ""
    return f"{len(spans)}<br>{items}{rest}"


SHOWN_SPANS = 4


def results_table(results) -> str:
    """An experiment's table: per strategy the outcome, the events, the OFF spans, the images
    processed, the time to converge and the final error."""
    head = (
        "strategy",
        "outcome",
        "events (n)",
        "events",
        "OFF intervals",
        "images processed / frames",
        "time to converge [s]",
        "final error [px]",
    )
    rows = []
    for strategy, r in results.items():
        m = r.metrics
        cells = (
            escape(strategy),
            escape(m["outcome"]),
            str(m["n_events"]),
            _event_list(r),
            off_list(r),
            f"{m['images_processed']} / {m['frames']}",
            num(m["t_final"]) if m["converged"] else "— (not converged)",
            num(m["final_error_px"], "{:.3f}"),
        )
        rows.append((f"strategy-{strategy}", cells))
    return html_table(head, rows)


COMPARISON_HEAD = (
    "strategy",
    "outcome",
    "events",
    "OFF intervals",
    "images processed / frames",
    "time to converge [s]",
    "final error [px]",
    "min border margin [px]",
    "prediction error [px]",
    "frame camera [MB]",
    "event camera [MB]",
)


def comparison_table(results, sc) -> str:
    """All strategies side by side on one scenario, with the data load per strategy."""
    rows = []
    for strategy, r in results.items():
        m = r.metrics
        d = data_load(r, sc)
        cells = (
            escape(strategy),
            escape(m["outcome"]),
            str(m["n_events"]),
            str(m["off_intervals"]),
            f"{m['images_processed']} / {m['frames']}",
            num(m["t_final"]) if m["converged"] else "—",
            num(m["final_error_px"], "{:.3f}"),
            num(m["min_border_margin_px"], "{:.1f}"),
            num(prediction_error(r), "{:.1f}"),
            num(d["frame_camera_bytes"] / MB),
            num(d["event_camera_bytes"] / MB, "{:.3f}"),
        )
        rows.append((f"strategy-{strategy}", cells))
    return html_table(COMPARISON_HEAD, rows, "results comparison")


def rate_cell(k: int, n: int) -> str:
    """``k/n (p %, 95 % CI lo–hi %)``, the interval Wilson's; a dash when ``n = 0``."""
    if n == 0:
        return "—"
    lo, hi = wilson_interval(k, n)
    return f"{k}/{n} ({100 * k / n:.0f} %, 95 % CI {100 * lo:.0f}–{100 * hi:.0f} %)"


SWEEP_HEAD = (
    "strategy",
    "converged (valid starts)",
    "invalid starts",
    "other outcomes",
    "events (mean)",
    "OFF intervals (mean)",
    "images processed (mean)",
    "time to converge, median [s]",
    "final error, median [px]",
    "min border margin, min [px]",
)


def sweep_table(rows, strategies, invalid: str) -> str:
    """A sweep summarised per strategy; rows with outcome ``invalid`` are counted apart."""
    out = []
    for s in strategies:
        rs = [r for r in rows if r["strategy"] == s]
        valid = [r for r in rs if r["outcome"] != invalid]
        conv = [r for r in valid if r["converged"]]
        others = Counter(r["outcome"] for r in valid if not r["converged"])

        def mean(key, valid=valid):
            return num(float(np.mean([r[key] for r in valid])), "{:.1f}") if valid else "—"

        margins = [r["min_border_margin_px"] for r in valid if math.isfinite(r["min_border_margin_px"])]
        cells = (
            escape(s),
            rate_cell(len(conv), len(valid)),
            str(len(rs) - len(valid)),
            escape(", ".join(f"{o}: {c}" for o, c in sorted(others.items()))) or "none",
            mean("n_events"),
            mean("off_intervals"),
            mean("images_processed"),
            num(median(r["t_converge"] for r in conv)),
            num(median(r["final_error_px"] for r in valid), "{:.3f}"),
            num(min(margins) if margins else None, "{:.1f}"),
        )
        out.append((f"strategy-{s}", cells))
    return html_table(SWEEP_HEAD, out, "results sweep")


def _condition_cell(rs) -> str:
    k = sum(r["converged"] for r in rs)
    fails = Counter(r["outcome"] for r in rs if not r["converged"])
    note = "" if not fails else " (" + escape(", ".join(f"{o} ×{c}" for o, c in sorted(fails.items()))) + ")"
    t_conv = median(r["t_converge"] for r in rs if r["converged"])
    return f"{k}/{len(rs)}{note}, {num(median(r['final_error_px'] for r in rs), '{:.3f}')} px, {num(t_conv)} s"


ROBUSTNESS_SUMMARY_HEAD = (
    "strategy",
    "converged (all conditions)",
    "final error, median [px]",
    "final error, max [px]",
    "time to converge, median [s]",
    "prediction error, median [px]",
)


def robustness_tables(rows, strategies, noise_levels, focal_errors) -> str:
    """The robustness grid: a summary per strategy, then one row per (σ, δ) condition."""
    head = ["pixel noise σ [px]", "focal error"] + [
        f"{escape(s)}: converged, median final error [px], median time to converge [s]" for s in strategies
    ]
    body = []
    for sigma in noise_levels:
        for delta in focal_errors:
            cells = [f"{sigma:g}", f"{100 * delta:+.0f} %"]
            for s in strategies:
                sel = (r for r in rows if r["strategy"] == s)
                cells.append(
                    _condition_cell([r for r in sel if r["pixel_noise_px"] == sigma and r["focal_error"] == delta])
                )
            body.append((f"condition-{sigma:g}-{delta:g}", cells))
    summary = []
    for s in strategies:
        rs = [r for r in rows if r["strategy"] == s]
        conv = [r for r in rs if r["converged"]]
        line = (
            escape(s),
            rate_cell(len(conv), len(rs)),
            num(median(r["final_error_px"] for r in rs), "{:.3f}"),
            num(max((r["final_error_px"] for r in rs), default=None), "{:.3f}"),
            num(median(r["t_converge"] for r in conv)),
            num(median(r["prediction_error_px"] for r in rs), "{:.1f}"),
        )
        summary.append((f"strategy-{s}", line))
    return (
        html_table(ROBUSTNESS_SUMMARY_HEAD, summary, "results robustness-summary")
        + "\n"
        + html_table(head, body, "results robustness")
    )


MOVING_HEAD = (
    "strategy",
    "outcome",
    "events",
    "OFF intervals",
    "images processed / frames",
    "time to converge [s]",
    "final error [px]",
    "prediction error [px]",
)


def moving_table(results) -> str:
    """The moving-target runs: per strategy the outcome, the OFF spans and the prediction error."""
    rows = []
    for s, r in results.items():
        m = r.metrics
        cells = (
            escape(s),
            escape(m["outcome"]),
            str(m["n_events"]),
            off_list(r),
            f"{m['images_processed']} / {m['frames']}",
            num(m["t_final"]) if m["converged"] else "—",
            num(m["final_error_px"], "{:.3f}"),
            num(prediction_error(r), "{:.1f}"),
        )
        rows.append((f"strategy-{s}", cells))
    return html_table(MOVING_HEAD, rows, "results moving")
