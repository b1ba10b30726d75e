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

from collections.abc import Sequence
from pathlib import Path

from ebvs_hybrid.analysis.sweep import INVALID_START, read_results
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.files import write_atomic
from ebvs_hybrid.report import study_sections as sections
from ebvs_hybrid.report.html import escape, text_table
from ebvs_hybrid.report.stats import Z95, wilson_interval

__all__ = ["wilson_interval", "build_report", "write_report", "Z95"]

CSS = (
    "body{font-family:system-ui,sans-serif;max-width:1250px;margin:2em auto;padding:0 1em;color:#222}"
    "table{border-collapse:collapse;margin:0.6em 0}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}"
    "th{background:#f3f3f3}td:first-child{text-align:left}img{max-width:100%;display:block;margin:0.5em 0}"
    "code{background:#f5f5f5;padding:0 3px}"
)


def _overview(title, source, rows, strategies, runs, invalid_runs) -> list[str]:
    return [
        f"<h1>{escape(title)}</h1>",
        "<p>"
        + (f"Source: <code>{escape(source)}</code>. " if source else "")
        + f"{len(runs)} perturbed starts × {len(strategies)} strategies ({', '.join(map(escape, strategies))}), "
        f"{len(rows)} rows. {len(invalid_runs)} {'start was' if len(invalid_runs) == 1 else 'starts were'} rejected by the scenario after the sweep's "
        f"redraws (<code>{INVALID_START}</code>: a joint outside its limits, a point behind the camera or a "
        "feature outside the image); they appear in the outcome table but not in any rate, histogram or "
        "difference below.</p>",
        *_invalid_reasons(rows, invalid_runs),
    ]


def _invalid_reasons(rows, invalid_runs, shown: int = 20) -> list[str]:
    """The rejected starts with the reason the sweep gave (``invalid_reason``), the first ``shown``."""
    if not invalid_runs:
        return []
    why = {}
    for r in rows:
        reason = r.get("invalid_reason")
        if r["outcome"] == INVALID_START and r["run"] not in why:
            why[r["run"]] = reason if isinstance(reason, str) and reason else "not recorded (an older sweep file)"
    more = f" (the first {shown} of {len(why)})" if len(why) > shown else ""
    table = text_table(["run", "why the start was rejected"], [[k, why[k]] for k in sorted(why)[:shown]], cls="invalid")
    return [f"<details><summary>Rejected starts{more}</summary>{table}</details>"]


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
    by: dict[str, list[dict]] = {}  # one pass over the rows (a filter per strategy would be R x S)
    for r in rows:
        by.setdefault(r["strategy"], []).append(r)
    strategies = list(by)
    runs = sorted({r["run"] for r in rows})
    valid = {s: [r for r in by[s] if r["outcome"] != INVALID_START] for s in strategies}
    invalid_runs = sorted({r["run"] for r in rows if r["outcome"] == INVALID_START})
    parts = _overview(title, source, rows, strategies, runs, invalid_runs)
    parts.append('<h2 id="convergence">1. Convergence</h2>')
    parts += sections.success_rate(valid, strategies)
    parts += sections.basin(valid, strategies, bins)
    parts += sections.scatter(rows, by, strategies, components)
    parts += sections.outcomes(rows, by, strategies, invalid_runs)
    parts += sections.events(valid, strategies)
    parts += sections.images_saved(valid, strategies)
    parts += sections.visibility(valid, by, strategies)
    parts += sections.specs(valid, strategies)
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{escape(title)}</title><style>{CSS}</style></head><body>\n" + "\n".join(parts) + "\n</body></html>\n"
    )


def write_report(results_path, out_path, title: str | None = None, progress: bool = False) -> Path:
    """Read a sweep file and write its HTML report atomically; returns the output path.
    ``progress``: say on stderr what is being done (reading, building the figures)."""
    out = Path(out_path)
    if out.suffix.lower() not in (".html", ".htm"):
        raise ModelError("out", str(out_path), "a file name ending in .html")
    if out.exists() and out.is_dir():
        raise ModelError("out", str(out_path), "a file (it is a directory)")
    from ebvs_hybrid.progress import bar as progress_bar

    rows = read_results(results_path)
    desc = f"report: {len(rows)} rows, building the figures"
    with progress_bar(
        total=1, desc=desc, unit="step", show=progress, announce=True, bar_format="{desc} [{elapsed}]"
    ) as bar:
        text = build_report(rows, title=title or f"Sweep report: {Path(results_path).name}", source=str(results_path))
        bar.update()

    write_atomic(out, text)
    return out
