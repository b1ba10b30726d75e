"""HTML helpers shared by the paper page (:mod:`ebvs_hybrid.report.paper_page`) and the sweep
page (:mod:`ebvs_hybrid.report.study`): escaping, number cells, tables and PNG embedding.

Every page is one self-contained file: a figure is rendered to PNG bytes (:func:`png_bytes`,
Agg, no screen) and embedded as a ``data:image/png;base64`` URI (:func:`figure_html`,
:func:`img_html`), so nothing is fetched when the page is opened.

Example
-------
>>> html_table(("a", "b"), [("row-x", ("1", "2"))])
'<table class="results">\\n<tr><th>a</th><th>b</th></tr>\\n<tr class="row-x"><td>1</td><td>2</td></tr>\\n</table>'
>>> num(float("nan")), num(1.234)
('—', '1.23')
"""

from __future__ import annotations

import base64
import io
import math
from collections.abc import Iterable, Sequence
from html import escape
from pathlib import Path

import numpy as np

__all__ = ["escape", "num", "fmt", "html_table", "text_table", "png_bytes", "figure_html", "img_html"]


def num(x, spec: str = "{:.2f}") -> str:
    """A float for a table cell; None or non-finite as an em dash."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return spec.format(x)


def fmt(x, spec: str = "{:.3g}") -> str:
    """A value for a sweep-page cell: None or non-finite as an en dash, integers as integers."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    if isinstance(x, (int, np.integer)) and not isinstance(x, bool):
        return str(int(x))
    return spec.format(x)


def html_table(head: Sequence[str], rows: Iterable[tuple[str, Sequence[str]]], cls: str = "results") -> str:
    """``rows``: ``(row class or "", cells)``; the head and the cells are HTML already."""
    out = ["<tr>" + "".join(f"<th>{h}</th>" for h in head) + "</tr>"]
    for klass, cells in rows:
        attr = f' class="{escape(klass)}"' if klass else ""
        out.append(f"<tr{attr}>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    return f'<table class="{cls}">\n' + "\n".join(out) + "\n</table>"


def text_table(header: Sequence, rows: Sequence[Sequence], cls: str = "") -> str:
    """A table of plain values (every head and cell escaped), with ``thead``/``tbody``."""
    head = "".join(f"<th>{escape(str(h))}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{escape(str(c))}</td>" for c in r) + "</tr>" for r in rows)
    return f'<table class="{cls}"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'


def png_bytes(fig, dpi: int = 100) -> bytes:
    """The figure rendered as PNG (Agg)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def _data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def figure_html(png: bytes, file: str, caption: str) -> str:
    """A ``<figure>`` with the PNG embedded, its id the file's stem, the file named in the caption."""
    return (
        f'<figure><img id="{escape(Path(file).stem)}" alt="{escape(caption)}" '
        f'src="{_data_uri(png)}"><figcaption>{escape(caption)} '
        f"(<code>{escape(file)}</code>)</figcaption></figure>"
    )


def img_html(fig, alt: str, dpi: int = 96) -> str:
    """An ``<img>`` of the figure, embedded."""
    return f'<img alt="{escape(alt)}" src="{_data_uri(png_bytes(fig, dpi))}">'
