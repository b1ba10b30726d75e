"""The page of ``ebvs compare`` (:mod:`ebvs_hybrid.analysis.compare`): one self-contained HTML file.

Sections: a Pareto figure (mean images processed against mean time to converge, one marker
per configuration in its strategy's style, the periodic ladder joined by a line; a filled
marker is a configuration whose every run converged, a hollow one is labelled with its success
rate), the verdict table (does each event-based strategy beat periodic IBVS at the same image
budget) and the table of every configuration.

Example
-------
>>> rows = [
...     dict(label="ibvs", strategy="ibvs", family="periodic", images_processed=60.0, t_converge_s=2.3,
...          success_rate=1.0),
...     dict(label="hold", strategy="hold", family="paper", images_processed=50.0, t_converge_s=3.2,
...          success_rate=0.5),
... ]
>>> fig = pareto_figure(rows, "paper-5.1")
>>> len(fig.axes)
1
"""

from __future__ import annotations

import base64
import html
import math

from ebvs_hybrid.analysis.compare import COLUMNS, verdicts
from ebvs_hybrid.report.figures import plain, strategy_style

__all__ = [
    "VERDICT_NOTE",
    "COLUMNS_NOTE",
    "pareto_figure",
    "pareto_png",
    "verdict_table",
    "configurations_table",
    "build_page",
    "write_page",
]

_CSS = (
    "body{font-family:sans-serif;max-width:1300px;margin:2em auto;padding:0 1em}"
    "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}"
    "th{background:#f3f3f3}td:first-child{text-align:left}.beats{background:#dfd}.loses{background:#fdd}"
    ".mixed,.ties{background:#ffd}img{max-width:100%}"
)


ADJUST_STEPS = 200  # adjustText's iterations placing the labels


def pareto_figure(rows: list[dict], title: str):
    """Images processed (mean) against time to converge (mean of the converged runs)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9.0, 5.5), layout="constrained")
    ax = fig.subplots()
    ladder = sorted((r for r in rows if r["family"] == "periodic"), key=lambda r: r["images_processed"])
    pts = [(r["images_processed"], r["t_converge_s"]) for r in ladder if math.isfinite(r["t_converge_s"])]
    if pts:
        ax.plot(*zip(*pts), color="tab:gray", lw=1, zorder=1, label="periodic IBVS, m = 1, 2, 3, ...")
    notes: dict[tuple[float, float], list[str]] = {}  # configurations at the same point share one label
    for r in rows:
        x, y = r["images_processed"], r["t_converge_s"]
        if not (math.isfinite(x) and math.isfinite(y)):
            continue
        st = strategy_style(r["strategy"])
        full = r["success_rate"] >= 1.0
        ax.scatter(
            [x],
            [y],
            marker=st.marker,
            s=70,
            zorder=2,
            color=st.colour if full else "none",
            edgecolors=st.colour,
            linewidths=1.5,
        )
        note = r["label"] if full else f"{r['label']} ({100 * r['success_rate']:.0f} % converged)"
        notes.setdefault((round(x, 6), round(y, 6)), []).append(note)
    ax.set_xlabel("images processed (mean over the runs)")
    ax.set_ylabel("time to converge [s] (mean over the converged runs)")
    ax.set_title(f"{plain(title)}: images against time to converge (filled: every run converged)", fontsize=10)
    ax.grid(alpha=0.3)
    if pts:
        ax.legend(loc="lower right", fontsize=8)
    _place_labels(fig, ax, notes, pts)
    return fig


def _place_labels(fig, ax, notes: dict, line: list) -> None:
    """One label per point (the configurations at it joined by "="), moved apart by
    adjustText so that none sits on another, on a marker or on the ladder's ``line`` (its
    segments sampled as points to avoid), each tied to its point by a thin line when moved."""
    import numpy as np
    from adjustText import adjust_text
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    if not notes:
        return
    xs, ys = [p[0] for p in notes], [p[1] for p in notes]
    for (x0, y0), (x1, y1) in zip(line, line[1:]):
        s = np.linspace(0.0, 1.0, 24)[1:-1]
        xs += list(x0 + s * (x1 - x0))
        ys += list(y0 + s * (y1 - y0))
    ax.margins(x=0.12, y=0.1)  # room inside the axes for the labels of the outermost points
    texts = [ax.text(x, y, plain(" = ".join(labels)), fontsize=8) for (x, y), labels in notes.items()]
    FigureCanvasAgg(fig)  # the renderer adjustText measures the labels with
    fig.draw_without_rendering()  # the constrained layout settled first: the axes as they will be drawn
    adjust_text(
        texts,
        x=xs,
        y=ys,
        ax=ax,
        expand=(1.15, 1.6),
        iter_lim=ADJUST_STEPS,  # a fixed count, not adjustText's default 1 s: the same figure on any machine
        arrowprops=dict(arrowstyle="-", color="0.45", lw=0.6),
    )


def pareto_png(rows: list[dict], title: str, dpi: int = 96) -> bytes:
    """:func:`pareto_figure` as PNG bytes."""
    from ebvs_hybrid.report.html import png_bytes

    return png_bytes(pareto_figure(rows, title), dpi)


def _img(png: bytes, alt: str) -> str:
    data = base64.b64encode(png).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


def _fmt(x) -> str:
    if isinstance(x, float):
        return "–" if not math.isfinite(x) else f"{x:.3g}"
    return html.escape(str(x))


def verdict_table(rows: list[dict], cls: str = "") -> str:
    """The verdicts (:func:`~ebvs_hybrid.analysis.compare.verdicts`) as an HTML table."""
    head = (
        "<tr><th>event-based strategy</th><th>images</th><th>success</th><th>t_converge [s]</th>"
        "<th>periodic at that budget</th><th>images</th><th>success</th><th>t_converge [s]</th><th>verdict</th></tr>"
    )
    body = []
    for v in verdicts(rows):
        if v["periodic"] is None:
            body.append(f"<tr><td>{html.escape(v['label'])}</td><td colspan=8>no periodic row at or below</td></tr>")
            continue
        r, p = v["row"], v["against"]
        cells = [r["images_processed"], r["success_rate"], r["t_converge_s"], p["label"]]
        cells += [p["images_processed"], p["success_rate"], p["t_converge_s"]]
        tds = "".join(f"<td>{_fmt(c)}</td>" for c in cells)
        body.append(
            f"<tr><td>{html.escape(v['label'])}</td>{tds}<td class='{v['verdict']}'>{html.escape(v['verdict'])}</td></tr>"
        )
    return f"<table{_cls(cls)}>{head}{''.join(body)}</table>"


def _cls(cls: str) -> str:
    return f' class="{html.escape(cls)}"' if cls else ""


def configurations_table(rows: list[dict], cls: str = "") -> str:
    """Every row, every column of :data:`~ebvs_hybrid.analysis.compare.COLUMNS`, as an HTML table."""
    head = "".join(f"<th>{html.escape(c)}</th>" for c in COLUMNS)
    table = "".join("<tr>" + "".join(f"<td>{_fmt(r[c])}</td>" for c in COLUMNS) + "</tr>" for r in rows)
    return f"<table{_cls(cls)}><tr>{head}</tr>{table}</table>"


VERDICT_NOTE = (
    "Each event-based strategy is set against the periodic IBVS configuration that processes the most "
    "images without processing more (Antunes and Hespanha: a trigger is judged against periodic control "
    "at the same average rate). <i>beats</i>: at least the success rate and at most the time to converge; "
    "<i>loses</i>: the periodic one is at least as good on both; <i>ties</i>: equal on both."
)
COLUMNS_NOTE = (
    "success_lo, success_hi: 95 % Wilson interval; t_converge_s: mean over the runs that converged; "
    "final_error_px: median; min_border_margin_px: the smallest over all runs; frame_camera_mb: mean bytes "
    "a frame camera sends (every frame for ibvs and threshold, which checks each frame); max_delay_s: the "
    "largest listed delay up to which at least 95 % of the valid starts converge at every listed delay "
    "(– : not computed, or not even the first)."
)


def build_page(rows: list[dict], scenario: str, n: int, seed: int, command: str = "") -> str:
    """The HTML text of the page."""
    parts = [
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">',
        f"<title>ebvs compare: {html.escape(scenario)}</title><style>{_CSS}</style></head><body>",
        f"<h1>Trigger rules at the same image budget: {html.escape(scenario)}</h1>",
        f"<p>{n} perturbed starts (seed {seed}), sampled engine. "
        + (f"Command: <code>{html.escape(command)}</code>. " if command else "")
        + VERDICT_NOTE
        + "</p>",
        _img(pareto_png(rows, scenario), "Pareto: images processed against time to converge"),
        "<h2>Verdicts</h2>",
        verdict_table(rows),
        "<h2>Every configuration</h2>",
        f"<p>{COLUMNS_NOTE}</p>",
        configurations_table(rows),
        "</body></html>\n",
    ]
    return "\n".join(parts)


def write_page(rows: list[dict], path, scenario: str, n: int, seed: int, command: str = ""):
    """``build_page`` written atomically (:func:`ebvs_hybrid.files.write_atomic`)."""
    from ebvs_hybrid.files import write_atomic

    write_atomic(path, build_page(rows, scenario, n, seed, command))
