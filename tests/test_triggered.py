"""The trigger strategies periodic, threshold and self-triggered on both engines
(ebvs_hybrid.hybrid.strategies.triggered): the limits that are ibvs, the held command, the
self-triggered bound on the recorded arc, the engines' agreement, the CLI."""

import json

import numpy as np
import pytest

import ebvs_hybrid
from ebvs_hybrid.cli.main import main
from ebvs_hybrid.hybrid.triggers import error_norm


def _same_run(a, b):
    assert a.outcome == b.outcome and a.images_processed == b.images_processed
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.twist, b.twist)
    assert [c.as_dict() for c in a.crossings] == [c.as_dict() for c in b.crossings]


@pytest.mark.parametrize("strategy, change", [("periodic", dict(image_every=1)), ("threshold", dict(sigma=0.0))])
def test_the_limits_are_ibvs_on_the_sampled_engine(paper51, strategy, change):
    for backend in ("reference", "compiled"):
        ibvs = ebvs_hybrid.simulate(paper51, "ibvs", engine="sampled", backend=backend)
        r = ebvs_hybrid.simulate(paper51.replace(**change), strategy, engine="sampled", backend=backend)
        _same_run(r, ibvs)  # bit for bit on the same backend
        assert np.all(r.mode == "ON") and r.images_processed == r.frames
    reference = ebvs_hybrid.simulate(paper51, "ibvs", engine="sampled", backend="reference")
    np.testing.assert_allclose(r.q, reference.q, rtol=0, atol=1e-9)


def test_periodic_processes_every_mth_frame_and_holds_the_command(paper52):
    r = ebvs_hybrid.simulate(paper52.replace(image_every=3), "periodic", engine="sampled")
    on = np.flatnonzero(r.mode == "ON")
    np.testing.assert_array_equal(on, np.arange(0, r.frames, 3))
    assert r.images_processed == on.size and r.outcome == "converged"
    for k in range(1, r.frames - 1):  # between images the camera twist is the last image's
        if r.mode[k] == "OFF_HOLD":
            np.testing.assert_array_equal(r.twist[k], r.twist[3 * (k // 3)])
    assert r.metrics["n_events"] == ebvs_hybrid.simulate(paper52, "ibvs", engine="sampled").metrics["n_events"]


def _image_gaps(r):
    """(t_i, t_next, s_i): each image instant, the next one and its true features."""
    on = np.flatnonzero(r.mode == "ON")
    times = r.t[on]
    return [(times[i], times[i + 1], r.features[on[i]]) for i in range(len(on) - 1)]


@pytest.mark.parametrize("engine", ["sampled", "continuous"])
@pytest.mark.parametrize("sigma, rho", [(0.9, 2.0), (0.6, 1.5), (0.5, 1.25)])
def test_the_self_triggered_bound_holds_along_the_recorded_arc(paper51, engine, sigma, rho):
    sc = paper51.replace(sigma=sigma, trigger_safety=rho)
    r = ebvs_hybrid.simulate(sc, "self-triggered", engine=engine)
    assert r.outcome == "converged"
    gaps = _image_gaps(r)
    assert max(t1 - t0 for t0, t1, _ in gaps) > 1.5 * sc.frame_period  # it does skip frames
    checked = 0
    for t0, t1, s_k in gaps:
        inside = (r.t > t0) & (r.t < t1)
        for s in r.features[inside]:
            assert error_norm(s, s_k) < sigma * error_norm(s, sc.s_star)
            checked += 1
    assert checked > 0


def test_self_triggered_waits_no_longer_than_the_threshold_rule_it_bounds(paper52):
    """Its first wait is a lower bound of the threshold rule's first one (same σ)."""
    sc = paper52.replace(sigma=0.8)
    st = ebvs_hybrid.simulate(sc, "self-triggered", engine="sampled")
    th = ebvs_hybrid.simulate(sc, "threshold", engine="sampled")
    assert _image_gaps(st)[0][1] <= _image_gaps(th)[0][1]
    assert st.images_processed >= th.images_processed


@pytest.mark.parametrize(
    "strategy, change",
    [("periodic", dict(image_every=4)), ("threshold", dict(sigma=0.5)), ("self-triggered", dict(sigma=0.9))],
)
def test_both_engines_agree_on_outcome_events_and_images(paper52, strategy, change):
    sc = paper52.replace(**change)
    s = ebvs_hybrid.simulate(sc, strategy, engine="sampled")
    c = ebvs_hybrid.simulate(sc, strategy, engine="continuous")
    assert s.outcome == c.outcome == "converged"
    assert [(e.feature, e.region, e.direction) for e in s.events] == [
        (e.feature, e.region, e.direction) for e in c.events
    ]
    assert abs(s.images_processed - c.images_processed) <= 1
    # the continuous arc's images are at frame instants
    t_on = c.t[c.mode == "ON"]
    np.testing.assert_allclose(t_on / sc.frame_period, np.round(t_on / sc.frame_period), atol=1e-9)


def test_auto_runs_them_on_the_compiled_backends(paper51):
    """Their flows are ON and the held camera twist, which the kernels have; the drivers own
    the image clock for every backend (the equality: tests/test_compiled_coverage.py)."""
    from ebvs_hybrid.engines.continuous.backends import select_model
    from ebvs_hybrid.engines.sampled.backends import select_backend
    from ebvs_hybrid.hybrid.automaton import Automaton

    for strategy in ("periodic", "threshold", "self-triggered"):
        assert select_backend("auto", paper51, strategy).name == "compiled"
        assert select_model("auto", Automaton(paper51, strategy)).name == "compiled"


def test_the_cli_reads_the_trigger_flags(capsys):
    args = ["simulate", "paper-5.1", "--strategy", "periodic", "--image-every", "4", "--engine", "sampled", "--json"]
    assert main(args) == 0
    m = json.loads(capsys.readouterr().out)
    assert m["strategy"] == "periodic" and m["images_processed"] == 13
    assert main(["simulate", "paper-5.1", "--strategy", "threshold", "--sigma", "1.5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["ebvs: error: --sigma: got '1.5'; allowed: a number in [0, 1)"]
