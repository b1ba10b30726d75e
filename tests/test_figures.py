"""The figure functions of ebvs_hybrid.figures (seed Fig. 6-11): shapes and annotations.

Sampled-engine runs only (a few hundredths of a second each); one figure per test.
"""

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

import ebvs_hybrid  # noqa: E402
from ebvs_hybrid import figures  # noqa: E402

STRATEGIES = ("ibvs", "hold", "predict")


@pytest.fixture(scope="module")
def runs():
    """{scenario: (Scenario, {strategy: result})} for both paper scenarios."""
    out = {}
    for name in ("paper-5.1", "paper-5.2"):
        sc = ebvs_hybrid.load_scenario(name)
        out[name] = (sc, {s: ebvs_hybrid.simulate(sc, strategy=s, engine="sampled") for s in STRATEGIES})
    return out


def _gid(artists, gid):
    return [a for a in artists if a.get_gid() == gid]


def test_trajectory_3d_one_3d_axes_a_path_per_strategy(runs):
    sc, rs = runs["paper-5.1"]
    fig = figures.trajectory_3d(rs, sc)
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 1
    ax = fig.axes[0]
    assert ax.name == "3d"
    assert len(ax.get_lines()) == len(STRATEGIES)
    # The desired position: one blue cross at fkine(q*).
    desired = _gid(ax.collections, "desired")
    assert len(desired) == 1
    x, y, z = desired[0]._offsets3d
    np.testing.assert_allclose([x[0], y[0], z[0]], sc.robot.fkine(sc.q_star)[:3, 3])
    # Each path starts at the flange position of the start pose.
    line = ax.get_lines()[0]
    xs, ys, zs = line.get_data_3d()
    np.testing.assert_allclose([xs[0], ys[0], zs[0]], sc.robot.fkine(rs["ibvs"].q[0])[:3, 3])
    assert "[m]" in ax.get_xlabel() and "[m]" in ax.get_zlabel()


def test_trajectory_3d_accepts_a_single_result(runs):
    sc, rs = runs["paper-5.2"]
    fig = figures.trajectory_3d(rs["predict"], sc)
    assert len(fig.axes[0].get_lines()) == 1


@pytest.mark.parametrize("name,strategy", [("paper-5.1", "hold"), ("paper-5.2", "predict"), ("paper-5.1", "ibvs")])
def test_image_trajectories_labels_every_event(runs, name, strategy):
    sc, rs = runs[name]
    r = rs[strategy]
    fig = figures.image_trajectories(r, sc)
    assert isinstance(fig, Figure) and len(fig.axes) == 1
    ax = fig.axes[0]
    labels = _gid(ax.texts, "event-label")
    assert [t.get_text() for t in labels] == [f"E{n}" for n in range(1, len(r.events) + 1)]
    assert r.events  # otherwise the check is vacuous
    # Each label sits on the crossing feature at the event time.
    for t, ev in zip(labels, r.events):
        k = figures.event_sample(r, ev)
        np.testing.assert_allclose(t.xy, r.features[k, :, ev.feature - 1])
        assert r.t[k] == pytest.approx(ev.t)
    # Image frame: 640x480, v axis down (origin top-left).
    assert ax.get_xlim() == (0, sc.regions.width)
    assert ax.get_ylim() == (sc.regions.height, 0)
    # The band (4 shaded strips) and one square per feature.
    assert len(_gid(ax.patches, "band")) == 4
    squares = _gid(ax.patches, "square")
    assert len(squares) == 4
    centres = np.array([[p.get_x() + p.get_width() / 2, p.get_y() + p.get_height() / 2] for p in squares]).T
    np.testing.assert_allclose(centres, sc.regions.s_star)
    assert {p.get_width() for p in squares} == {sc.regions.square}
    assert "[px]" in ax.get_xlabel() and "[px]" in ax.get_ylabel()


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_velocities_shade_every_off_span(runs, strategy):
    sc, rs = runs["paper-5.1"]
    r = rs[strategy]
    fig = figures.velocities(r)
    assert isinstance(fig, Figure) and len(fig.axes) == 2
    ax_v, ax_w = fig.axes
    n_off = r.metrics["off_intervals"]
    if strategy == "hold":
        assert n_off >= 1  # otherwise the check below is vacuous
    for ax in (ax_v, ax_w):
        assert len(_gid(ax.patches, "off-span")) == n_off
        assert len(_gid(ax.patches, "on-span")) >= 1
        assert len(_gid(ax.lines, "event-line")) == len(r.events)
        assert len(ax.get_lines()) >= 3
    assert [t.get_text() for t in _gid(ax_v.texts, "event-label")] == [f"E{n}" for n in range(1, len(r.events) + 1)]
    assert "m/s" in ax_v.get_ylabel() and "rad/s" in ax_w.get_ylabel() and "[s]" in ax_w.get_xlabel()


def test_on_spans_complement_off_spans():
    from ebvs_hybrid.metrics import off_spans, on_spans

    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    mode = np.array(["ON", "OFF_HOLD", "OFF_HOLD", "ON", "ON"])
    assert [s[:2] for s in on_spans(t, mode)] == [(0.0, 1.0), (3.0, 4.0)]
    assert [s[:2] for s in off_spans(t, mode)] == [(1.0, 3.0)]


def test_border_margins_one_line_per_strategy_reaching_the_metric(runs):
    sc, rs = runs["paper-5.1"]
    fig = figures.border_margins(rs, sc)
    (ax,) = fig.axes
    lines = _gid(ax.lines, "margin")
    assert len(lines) == len(rs)
    for line, r in zip(lines, rs.values()):
        assert np.nanmin(line.get_ydata()) == pytest.approx(r.metrics["min_border_margin_px"])


def test_velocities_ignore_the_trailing_nan(runs):
    sc, rs = runs["paper-5.2"]
    r = rs["predict"]
    fig = figures.velocities(r)
    for line in fig.axes[0].get_lines()[:3]:
        if line.get_gid() != "event-line":
            assert np.all(np.isfinite(line.get_ydata()))


def test_every_strategy_has_its_own_colour():
    colours = [figures.strategy_style(s)[0] for s in ebvs_hybrid.Strategy]
    assert len(set(colours)) == len(colours)
