"""ebvs_hybrid.report.html: cells, tables and embedded PNGs."""

import base64
import io
import math
import re

import matplotlib.image as mpimg
import numpy as np
from matplotlib.figure import Figure

from ebvs_hybrid.report.html import figure_html, fmt, html_table, img_html, num, png_bytes, text_table


def test_number_cells():
    assert num(None) == num(math.nan) == num(math.inf) == "—"
    assert num(1.23456, "{:.3f}") == "1.235"
    assert fmt(None) == fmt(math.nan) == "–"
    assert fmt(np.int64(7)) == "7" and fmt(0.000123456) == "0.000123"
    assert fmt(True, "{}") == "True"  # a bool is no count


def test_tables_escape_what_they_must():
    t = html_table(("a<b",), [('x"y', ("<i>1</i>",)), ("", ("2",))])
    assert '<tr class="x&quot;y"><td><i>1</i></td></tr>' in t  # cells are HTML already
    assert "<tr><td>2</td></tr>" in t and "<th>a<b</th>" in t
    t = text_table(["a<b"], [["<i>"]], cls="k")
    assert t.startswith('<table class="k"><thead>') and "&lt;i&gt;" in t and "<th>a&lt;b</th>" in t


def _figure():
    fig = Figure(figsize=(12.5, 2.0))
    fig.subplots().plot([0, 1], [1, 0])
    return fig


def test_embedded_png_decodes_to_the_figure_size():
    png = png_bytes(_figure(), dpi=100)
    html = figure_html(png, "dir/a_b.png", 'caption "1" <x>')
    assert 'id="a_b"' in html and "caption &quot;1&quot; &lt;x&gt;" in html
    b64 = re.search(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', html).group(1)
    assert base64.b64decode(b64) == png
    assert mpimg.imread(io.BytesIO(png), format="png").shape[:2] == (200, 1250)
    b64 = re.search(r'base64,([A-Za-z0-9+/=]+)"', img_html(_figure(), "alt", dpi=96)).group(1)
    assert mpimg.imread(io.BytesIO(base64.b64decode(b64)), format="png").shape[1] == 1200
