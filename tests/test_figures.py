"""The figure functions of ebvs_hybrid.report.figures (seed Fig. 6-11): shapes and annotations.

Sampled-engine runs only (a few hundredths of a second each); one figure per test.
"""

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from matplotlib.figure import Figure

import ebvs_hybrid
from ebvs_hybrid.report import figures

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
    assert isinstance(fig, Figure) and len(fig.axes) == 4
    n_off = r.metrics["off_intervals"]
    if strategy == "hold":
        assert n_off >= 1  # otherwise the check below is vacuous
    for ax in fig.axes:
        assert len(_gid(ax.patches, "off-span")) == n_off
        assert len(_gid(ax.patches, "on-span")) >= 1
        assert len(_gid(ax.lines, "event-line")) == len(r.events)
        assert len(ax.get_lines()) >= 3
    ee_v, cam_v, ee_w, cam_w = fig.axes
    assert [t.get_text() for t in _gid(ee_v.texts, "event-label")] == [f"E{n}" for n in range(1, len(r.events) + 1)]
    assert "m/s" in ee_v.get_ylabel() and "rad/s" in ee_w.get_ylabel() and "[s]" in ee_w.get_xlabel()
    assert "base frame" in ee_v.get_ylabel() and "camera frame" in cam_v.get_ylabel()


def test_the_end_effector_velocity_is_the_flange_motion(runs):
    """Oracle: central finite differences of the forward kinematics along the joint rates the
    frame loop held (``q̇_k = (q_{k+1} - q_k)/T``)."""
    sc, rs = runs["paper-5.1"]
    r = rs["hold"]
    v = r.flange_twist()
    h = 1e-6
    for k in range(0, len(r.t) - 1, 5):
        qd = (r.q[k + 1] - r.q[k]) / (r.t[k + 1] - r.t[k])
        fd = (sc.robot.fkine(r.q[k] + h * qd)[:3, 3] - sc.robot.fkine(r.q[k] - h * qd)[:3, 3]) / (2 * h)
        np.testing.assert_allclose(v[k, :3], fd, atol=1e-7)


def test_base_frame_hold_is_constant_in_fig9(runs):
    """Seed Fig. 9: with the base-frame hold the end-effector's linear velocity is constant
    in every red (OFF) span (the ideal arm: under the speed limits only its direction is kept);
    the zoom frames the OFF spans."""
    sc, _ = runs["paper-5.1"]
    r = ebvs_hybrid.simulate(sc.replace(limits=False), strategy="hold", engine="sampled")
    fig = figures.fig9(r)
    (ax,) = fig.axes
    assert (
        ax.get_title(loc="left").startswith("Fig. 9")
        and len(_gid(ax.patches, "off-span")) == r.metrics["off_intervals"]
    )
    v = r.flange_twist()[:, :3]
    for t0, t1, _ in figures.off_spans(r.t, r.mode):
        k = np.flatnonzero((r.t > t0) & (r.t < t1) & (r.mode != "ON"))
        np.testing.assert_allclose(v[k], np.broadcast_to(v[k[0]], v[k].shape), atol=5e-4 * np.abs(v[k[0]]).max())
    lo, hi = ax.get_xlim()
    offs = figures.off_spans(r.t, r.mode)
    assert lo <= offs[0][0] and hi >= offs[-1][1]


def test_hybrid_time_domain_has_a_flow_per_j_and_a_jump_per_increment(runs):
    sc, rs = runs["paper-5.1"]
    r = rs["hold"]
    (ax,) = figures.hybrid_time_domain(r).axes
    flows, jumps = _gid(ax.lines, "flow"), _gid(ax.lines, "jump")
    assert len(flows) == len(np.unique(r.j)) and len(jumps) == len(flows) - 1
    assert sum(ln.get_ydata()[1] - ln.get_ydata()[0] for ln in jumps) == r.j[-1] - r.j[0]


def test_off_pieces_drawn_on_the_3d_path(runs):
    sc, rs = runs["paper-5.1"]
    ax = figures.trajectory_3d(rs, sc).axes[0]
    assert len(_gid(ax.collections, "off-piece")) == sum(r.metrics["off_intervals"] for r in rs.values())


def test_figures_are_wide_enough_to_read(runs):
    sc, rs = runs["paper-5.1"]
    for fig in (
        figures.trajectory_3d(rs, sc),
        figures.image_trajectories(rs["hold"], sc),
        figures.velocities(rs["hold"]),
        figures.fig9(rs["hold"]),
        figures.hybrid_time_domain(rs["hold"]),
        figures.border_margins(rs, sc),
    ):
        assert fig.get_figwidth() * 100 >= 1200


def test_squares_take_their_features_colour(runs):
    sc, rs = runs["paper-5.1"]
    ax = figures.image_trajectories(rs["hold"], sc).axes[0]
    import matplotlib.colors as mc

    for i, sq in enumerate(_gid(ax.patches, "square")):
        assert mc.same_color(sq.get_edgecolor()[:3], figures.FEATURE_COLORS[i])


def test_on_spans_complement_off_spans():
    from ebvs_hybrid.hybrid.metrics import off_spans, on_spans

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


def test_every_strategy_has_its_own_colour_line_style_and_marker_pair():
    styles = [figures.strategy_style(s) for s in ebvs_hybrid.Strategy]
    assert len({s.colour for s in styles}) == len(styles) and len({s.marker for s in styles}) == len(styles)


TEX = r"a$\frac{b$_c^d\e"  # unbalanced mathtext if parsed: matplotlib raises at draw time


def _texts(fig):
    from matplotlib.text import Text

    return [t.get_text() for t in fig.findobj(Text)]


def test_plain_text_never_starts_mathtext():
    from matplotlib.cbook import is_math_text

    for text in (TEX, "$x$", r"\$$", "$$$", "a_b^c\\d", ""):
        out = figures.plain(text)
        assert not is_math_text(out)
        assert out.replace(r"\$", "$") == text  # what matplotlib then prints, literally


def test_a_scenario_named_with_tex_specials_is_drawn_literally(tmp_path):
    import tomllib

    from ebvs_hybrid.report.html import png_bytes
    from ebvs_hybrid.scenario.definition import scenario_to_toml

    data = tomllib.loads(scenario_to_toml(ebvs_hybrid.load_scenario("paper-5.1")))
    data["name"] = TEX
    import tomli_w

    path = tmp_path / "tex.toml"
    path.write_text(tomli_w.dumps(data))
    sc = ebvs_hybrid.load_scenario(path)
    assert sc.name == TEX
    r = ebvs_hybrid.simulate(sc, strategy="hold", engine="sampled")
    for fig in (
        figures.trajectory_3d({"hold": r}, sc),
        figures.image_trajectories(r, sc),
        figures.velocities(r),
        figures.fig9(r),
        figures.hybrid_time_domain(r),
        figures.border_margins({"hold": r}, sc),
    ):
        assert png_bytes(fig, dpi=30)[:4] == b"\x89PNG"  # drawn: no mathtext parse error
        assert any(TEX in t.replace(r"\$", "$") for t in _texts(fig))
