"""ebvs_hybrid.report.paper_figures: which figures a paper experiment gets, as decodable PNGs."""

import io

import matplotlib.image as mpimg

import ebvs_hybrid
from ebvs_hybrid.report.paper_figures import Experiment, experiment_figures
from ebvs_hybrid.scenario.definition import load_scenario


def test_experiment_figures_per_strategy():
    sc = load_scenario("paper-5.2")
    results = {s: ebvs_hybrid.simulate(sc, strategy=s, engine="sampled") for s in ("ibvs", "predict")}
    exp = Experiment("paper-5.2", "§5.2", "title", ("10", "11", "8"), "predict")
    shots = experiment_figures(exp, sc, results)
    # ibvs has no OFF span (no Fig. 9) and is not the seed's strategy (no hybrid time domain)
    assert sorted(shots) == sorted(
        ["trajectory3d", "visibility", "ibvs_image", "ibvs_velocity", "ibvs_joint_rates"]
        + ["predict_image", "predict_velocity", "predict_fig9", "predict_hybrid_time", "predict_joint_rates"]
    )
    assert "speed limit" in shots["predict_joint_rates"].caption
    assert shots["predict_fig9"].file == "paper-5.2_predict_fig9.png" and "Fig. 9" in shots["predict_fig9"].caption
    assert "seed Fig. 10" in shots["trajectory3d"].caption
    for shot in shots.values():
        assert mpimg.imread(io.BytesIO(shot.png), format="png").shape[1] >= 1200
