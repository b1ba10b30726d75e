"""The page of ebvs compare (ebvs_hybrid.report.compare_page): figure, verdicts, table, escaping."""

import math

from ebvs_hybrid.analysis.compare import COLUMNS
from ebvs_hybrid.report.compare_page import build_page, pareto_figure, write_page


def _row(label, strategy, family, images, success, t, **kw):
    r = {c: "" for c in COLUMNS}
    r.update(label=label, strategy=strategy, family=family, images_processed=images, success_rate=success)
    r.update(t_converge_s=t, **kw)
    return r


ROWS = [
    _row("hold <b>", "hold", "paper", 40.0, 0.5, 3.0),
    _row("threshold σ=0.5", "threshold", "event-triggered", 13.0, 1.0, 1.9),
    _row("ibvs", "ibvs", "periodic", 59.0, 1.0, 2.3),
    _row("periodic m=4", "periodic", "periodic", 13.0, 1.0, 1.9),
    _row("periodic m=8", "periodic", "periodic", 7.0, 0.0, math.nan),
]


def test_the_figure_draws_every_converging_configuration_and_the_ladder():
    ax = pareto_figure(ROWS, "x").axes[0]
    assert len(ax.collections) == 4  # the row that never converged has no time to converge
    assert len(ax.lines) == 1 and list(ax.lines[0].get_xdata()) == [13.0, 59.0]
    notes = [t.get_text() for t in ax.texts]
    assert "hold <b> (50 % converged)" in notes and "ibvs" in notes
    assert "threshold σ=0.5 = periodic m=4" in notes  # one label for the configurations at one point


def test_the_page_has_the_verdicts_and_escapes(tmp_path):
    page = build_page(ROWS, "paper-5.1", 5, 0, command="ebvs compare paper-5.1 --n 5")
    assert "hold &lt;b&gt;" in page and "hold <b>" not in page
    assert "class='ties'>ties" in page  # threshold σ=0.5 against periodic m=4: equal on both
    assert "class='loses'>loses" in page  # hold (40 images) against periodic m=4 (13): worse on both
    write_page(ROWS, tmp_path / "p.html", "paper-5.1", 5, 0)
    assert (tmp_path / "p.html").read_text().startswith("<!DOCTYPE html>")


def test_the_labels_do_not_overlap():
    """The crowded corners of a real comparison (paper-5.1, 8 starts): predict, odometry and
    ibvs within a few images of each other, periodic m=5 beside threshold σ=0.8. Every label
    is drawn clear of every other one (adjustText)."""
    rows = [
        _row("hold", "hold", "paper", 46.9, 0.875, 2.78),
        _row("predict", "predict", "paper", 54.0, 1.0, 2.265),
        _row("odometry", "odometry", "paper", 53.8, 1.0, 2.255),
        _row("threshold σ=0.5", "threshold", "event-triggered", 12.4, 1.0, 1.875),
        _row("threshold σ=0.8", "threshold", "event-triggered", 9.1, 1.0, 1.725),
        _row("ibvs", "ibvs", "periodic", 57.4, 1.0, 2.255),
        _row("periodic m=4", "periodic", "periodic", 12.4, 1.0, 1.875),
        _row("periodic m=5", "periodic", "periodic", 9.2, 1.0, 1.73),
        _row("periodic m=6", "periodic", "periodic", 7.0, 1.0, 1.595),
    ]
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = pareto_figure(rows, "paper-5.1")
    renderer = FigureCanvasAgg(fig).get_renderer()
    fig.draw(renderer)
    labels = [t for t in fig.axes[0].texts if t.get_text()]
    assert len(labels) == 8  # threshold σ=0.5 = periodic m=4 share one
    boxes = [t.get_window_extent(renderer) for t in labels]
    crossing = [
        (labels[i].get_text(), labels[k].get_text())
        for i in range(len(boxes))
        for k in range(i + 1, len(boxes))
        if boxes[i].overlaps(boxes[k])
    ]
    assert not crossing
