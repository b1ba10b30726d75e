"""ebvs_hybrid.report.basin_map: one figure per strategy in the report's outcome colours, the
converged set's boundary, the start and the desired pose marked; the report's section."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.colors import to_hex

from ebvs_hybrid.analysis.basin import basin
from ebvs_hybrid.report.basin_map import basin_figure, basin_pngs, basin_section
from ebvs_hybrid.report.study_plots import OUTCOME_COLOURS


@pytest.fixture(scope="module")
def b():
    return basin("paper-5.1", "2,4", 25.0, 6, "hold")


def _cells(fig):
    return next(c for c in fig.axes[0].collections if c.get_gid() == "cells")


def test_outcome_cells_take_the_reports_colours(b):
    fig = basin_figure(b, "hold", "outcome")
    mesh = _cells(fig)
    outcomes = b.values("hold", "outcome")
    colours = mesh.cmap(mesh.norm(mesh.get_array())).reshape(-1, 4)  # the mesh is [b, a]
    for (a, bb), o in np.ndenumerate(outcomes):
        assert to_hex(colours[bb * b.grid + a]) == to_hex(OUTCOME_COLOURS[o]), o
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any(t.startswith("converged (") for t in labels)
    assert "boundary of the converged set" in labels and any("start q0" in t for t in labels)
    assert any("desired pose q*" in t for t in labels)
    ax = fig.axes[0]
    assert [ln.get_gid() for ln in ax.lines] == ["start", "desired"]  # q* lies on this map
    x, y = ax.lines[1].get_data()
    assert (x[0], y[0]) == pytest.approx(b.desired_deg)
    assert ax.collections[-1].get_gid() != "cells"  # the contour, above the cells


def test_a_metric_map_has_a_colour_bar_and_grey_where_there_is_none(b):
    fig = basin_figure(b, "hold", "time")
    mesh = _cells(fig)
    assert len(fig.axes) == 2 and "time to converge" in fig.axes[1].get_ylabel()
    assert np.ma.getmaskarray(mesh.get_array()).sum() == int((b.values("hold", "outcome") != "converged").sum())


def test_pngs_and_the_section(b):
    pngs = basin_pngs(b, dpi=40)
    assert list(pngs) == ["hold"] and pngs["hold"].startswith(b"\x89PNG")
    html = basin_section(
        [("§5.1", b, {"hold": ("basin_paper-5.1_hold.png", pngs["hold"])}, "basin_paper-5.1.csv")], 6, 25.0, (2, 4)
    )
    assert 'id="basin-map"' in html and 'id="basin_paper-5.1_hold"' in html and "basin_paper-5.1.csv" in html
    assert "--joints 2,4 --range 25 --grid 6" in html
