"""ebvs_hybrid.report.study_plots: the basin panel's rates and intervals, figure sizes."""

import numpy as np
import pytest

from ebvs_hybrid.report.stats import wilson_interval
from ebvs_hybrid.report.study_plots import basin_panel, figure, style


def test_basin_panel_draws_each_bins_rate_and_wilson_interval():
    fig, axs = figure(7.0, 3.4)
    ax = axs[0, 0]
    edges = np.array([0.0, 1.0, 2.0])
    x = np.array([0.2, 0.4, 0.6, 1.5, 1.7])
    ok = np.array([True, True, False, False, False])
    counts = basin_panel(ax, edges, {"hold": (x, ok), "predict": (x, np.ones(5, bool))}, ["hold", "predict"])
    assert counts == [("hold", 0, 3, 2), ("hold", 1, 2, 0), ("predict", 0, 3, 3), ("predict", 1, 2, 2)]
    line = ax.lines[0]  # hold's markers: the rate per bin, left of the bin centre
    np.testing.assert_allclose(line.get_ydata(), [2 / 3, 0.0])
    assert all(xd < c for xd, c in zip(line.get_xdata(), (0, 1)))
    bars = ax.containers[0].lines[2][0].get_segments()  # hold's error bars
    lo, hi = wilson_interval(2, 3)
    assert bars[0][:, 1] == pytest.approx([lo, hi])
    assert ax.get_legend() is not None and style("hold", 0)["marker"] == "o"
    assert fig.get_figwidth() >= 12.5
