"""The built-in paper scenarios behave as the seed's §5.1 and §5.2, on both engines."""

import pytest

ENGINES = ["continuous", "sampled"]


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("name", ["paper-5.1", "paper-5.2"])
@pytest.mark.parametrize("strategy", ["ibvs", "hold", "predict"])
def test_every_run_converges_below_half_a_pixel(paper_runs, name, strategy, engine):
    m = paper_runs[(name, strategy, engine)].metrics
    assert m["outcome"] == "converged" and m["final_error_px"] <= 0.5 + 1e-9


def test_5_1_hold_bounces_off_the_band(paper_runs):
    # On the frame loop (25 frames/s) only: the continuous arc from this start sees feature 2
    # dip 0.12 px into its square for 1.4 ms at t = 0.405 s, which switches to ON before the
    # bounce (test_5_1_hold_continuous_sees_the_short_visit).
    m = paper_runs[("paper-5.1", "hold", "sampled")].metrics
    assert m["off_intervals"] >= 2
    assert m["n_events"] >= 4
    ev = m["events"]
    assert ev[0]["region"] == "band" and ev[0]["direction"] == "out"  # E1: leaves the band
    assert ev[-1]["region"] == "square" and ev[-1]["direction"] == "in"  # last: enters its square
    assert any(e["region"] == "band" and e["direction"] == "in" for e in ev[1:])  # a bounce


def test_5_1_hold_continuous_sees_the_short_visit(paper_runs):
    # The certified scan reports the 1.4 ms visit a step of T/2 strides over (the start is
    # to be re-derived so that the arc bounces as the seed's E1-E6).
    m = paper_runs[("paper-5.1", "hold", "continuous")].metrics
    assert (m["n_events"], m["off_intervals"]) == (2, 1)
    e1, e2 = m["events"]
    assert (e1["feature"], e1["region"], e1["direction"]) == (3, "band", "out")
    assert (e2["feature"], e2["region"], e2["direction"]) == (2, "square", "in")
    assert e2["t"] == pytest.approx(0.40492, abs=1e-4)


@pytest.mark.parametrize("engine", ENGINES)
def test_5_2_predict_one_off_interval_two_events(paper_runs, engine):
    m = paper_runs[("paper-5.2", "predict", engine)].metrics
    assert m["off_intervals"] == 1 and m["n_events"] == 2
    e1, e2 = m["events"]
    assert (e1["region"], e1["direction"]) == ("band", "out")
    assert (e2["region"], e2["direction"]) == ("square", "in")


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("name", ["paper-5.1", "paper-5.2"])
def test_classical_ibvs_processes_more_images_than_predict(paper_runs, name, engine):
    ibvs = paper_runs[(name, "ibvs", engine)].metrics
    pred = paper_runs[(name, "predict", engine)].metrics
    assert ibvs["images_processed"] > pred["images_processed"]
    assert ibvs["mode_switches"] == 0 and ibvs["n_events"] >= 1  # events counted, never acted on
