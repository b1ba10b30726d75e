"""The CasADi-planned blind-zone path of predict-fov."""

import numpy as np
import pytest

import ebvs_hybrid
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.servo.fov_prediction import FovPredictor
from ebvs_hybrid.servo.prediction import FeaturePredictor
from ebvs_hybrid.servo.vvs import estimate_pose


@pytest.fixture(scope="module")
def setting(paper52):
    cMo_e = estimate_pose(paper52.camera, paper52.P_o, paper52.s_star).cMo
    return paper52, cMo_e


def test_same_end_points_as_the_straight_line(setting):
    sc, cMo_e = setting
    cMo_s = sm.transl(0.05, -0.03, 0.08) @ cMo_e
    p = FovPredictor(sc.camera, sc.P_o, cMo_s, cMo_e, 0.4, sc.regions)
    np.testing.assert_allclose(p.pose(0.0), cMo_s, atol=1e-9)
    np.testing.assert_allclose(p.features(60.0), sc.s_star, atol=1e-6)


def test_straight_line_kept_when_it_has_the_margin(setting):
    sc, cMo_e = setting
    cMo_s = sm.transl(0.0, 0.0, 0.02) @ cMo_e  # a small approach: features stay central
    p = FovPredictor(sc.camera, sc.P_o, cMo_s, cMo_e, 0.4, sc.regions)
    line = FeaturePredictor(sc.camera, sc.P_o, cMo_s, cMo_e, 0.4)
    assert not p.planned
    for tau in (0.1, 0.3, 1.0):
        np.testing.assert_allclose(p.features(tau), line.features(tau), atol=1e-12)


def test_planned_path_keeps_the_margin_the_straight_line_loses(setting):
    sc, cMo_e = setting
    # On the paper's geometry the straight line is benign (it dips ~26 px at worst from
    # starts found by search); ask for 80 px beyond the band, which this start's straight
    # path (a 92° turn about the optical axis) breaks mid-way while both ends keep it.
    cMo_s = sm.transl(0.146, 0.118, 0.081) @ sm.rpy2tr(-0.295, -0.271, 1.603) @ cMo_e
    line = FeaturePredictor(sc.camera, sc.P_o, cMo_s, cMo_e, 0.4)
    p = FovPredictor(sc.camera, sc.P_o, cMo_s, cMo_e, 0.4, sc.regions, margin_px=80.0)
    assert p.straight_margin_px < sc.regions.band + 80
    assert p.planned
    assert p.planned_margin_px > p.straight_margin_px + 1.0
    # The planned path meets the ramped requirement at every waypoint (to IPOPT's tolerance).
    assert np.all(p._waypoint_margins()[1:] >= p._required()[1:] - 1e-3)
    assert line.features(0.0) == pytest.approx(p.features(0.0))


@pytest.mark.parametrize("engine", ["continuous", "sampled"])
def test_predict_fov_runs_the_paper_scenarios(engine):
    r = ebvs_hybrid.simulate("paper-5.2", strategy="predict-fov", engine=engine)
    assert r.outcome == "converged" and r.metrics["off_intervals"] == 1
    assert "fov_margin_gain_px" in r.diagnostics
