"""The sampled engine's backends agree (issue "Engines you can trust", item 2): on the paper
scenarios and on 200 seeded starts every backend gives the reference's outcome, crossings,
events, modes and metrics; ``backend=`` picks and refuses explicitly."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from helpers import FIRST_51_Q0_DEG

import ebvs_hybrid
from ebvs_hybrid import load_scenario
from ebvs_hybrid.analysis.sweep import draw_perturbations
from ebvs_hybrid.engines.codegen.frame_kernel import scenario_kernel
from ebvs_hybrid.engines.sampled.backends import select_backend
from ebvs_hybrid.engines.sampled.batch import METRIC_NAMES, simulate_batch
from ebvs_hybrid.engines.sampled.compiled import CompiledBackend
from ebvs_hybrid.engines.sampled.driver import run_sampled
from ebvs_hybrid.errors import ModelError

FAST = ("compiled", "vm")
CASES = [(n, s) for n in ("paper-5.1", "paper-5.2", "zeno-edge") for s in ("ibvs", "hold", "predict")]
RTOL = 1e-9  # continuous values, relative to max(1, |x|)


def crossing_list(r):
    return [(c.t, c.j, c.feature, c.region, c.direction, c.event) for c in r.crossings]


def close(a, b, tol=RTOL) -> bool:
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return abs(a - b) <= tol * max(1.0, abs(b))


def assert_same_run(a, b, tol=RTOL):
    """Same outcome, samples, modes, jump counters, crossings and events; the metrics to ``tol``."""
    assert (a.outcome, a.frames, a.images_processed) == (b.outcome, b.frames, b.images_processed)
    assert np.array_equal(a.t, b.t) and np.array_equal(a.j, b.j) and np.array_equal(a.mode, b.mode)
    assert crossing_list(a) == crossing_list(b)
    for k, v in a.metrics.items():
        w = b.metrics[k]
        if k == "time_in_mode":
            assert v == w
        elif isinstance(v, float):
            assert close(v, w, tol), (k, v, w)
        else:
            assert v == w, k


VARIANTS = {
    "paper-5.1-camera-hold": ("paper-5.1", {"hold_frame": "camera"}),
    "paper-5.1-camera-line": ("paper-5.1", {"prediction_path": "camera-line"}),
    "paper-5.2-camera-line": ("paper-5.2", {"prediction_path": "camera-line"}),
}


@pytest.mark.compiled_c  # the frame kernel's single runs compiled by the C compiler
@pytest.mark.parametrize(
    "name,strategy",
    CASES
    + [("paper-5.1-camera-hold", "hold"), ("paper-5.1-camera-line", "predict"), ("paper-5.2-camera-line", "predict")],
)
def test_every_backend_is_the_reference_on_the_paper_scenarios(name, strategy):
    base, changes = VARIANTS.get(name, (name, {}))
    sc = load_scenario(base).replace(**changes)
    ref = run_sampled(sc, strategy, backend="reference")
    for backend in FAST:
        r = run_sampled(sc, strategy, backend=backend)
        assert_same_run(r, ref)
        np.testing.assert_allclose(r.q, ref.q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(r.twist, ref.twist, rtol=0, atol=1e-11)
        np.testing.assert_allclose(r.features, ref.features, rtol=0, atol=1e-9)
        np.testing.assert_allclose(r.controller_features, ref.controller_features, rtol=0, atol=1e-9)
    assert ebvs_hybrid.simulate(sc, strategy=strategy, engine="sampled").frames == ref.frames  # auto: compiled
    assert scenario_kernel(sc).compiled is not None  # the runs above were the C compiler's kernel


def test_the_moving_target_runs_on_every_backend():
    """wMo(t) P_o is an input of the frame kernel (tests/test_compiled_coverage.py has the rest)."""
    sc = load_scenario("moving-target")
    assert select_backend("auto", sc, "ibvs").name == "compiled"
    a, b = run_sampled(sc, "ibvs"), run_sampled(sc, "ibvs", backend="reference")
    assert_same_run(a, b)
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-9)


@pytest.mark.compiled_c  # the batch's C column loop
def test_200_seeded_starts_agree_on_every_backend_single_runs_and_batches():
    """paper-5.1's 200 raw sweep draws (seed 1, before any redraw): the batches on every backend give the reference
    batch's outcomes, event, crossing and mode counts, crossing logs and float metrics to
    1e-9 (ibvs, predict). Hold runs fly open loop while blind, through the damped zone of a
    singularity for some, and multiply a rounding difference by up to 1e5: their floats
    agree to 1e-7, and all but 2% of them to 1e-9. Single runs are those of the batch
    (test_batch holds the batch to the single runs bit for bit)."""
    sc = load_scenario("paper-5.1")
    dq = draw_perturbations(sc, 200, 1)  # the raw draws, rejected starts included (invalid rows)
    q0s = sc.q0[None, :] + np.radians(dq)
    for strategy in ("ibvs", "hold", "predict"):
        ref = simulate_batch(sc, q0=q0s, strategy=strategy, backend="reference")
        assert ref.valid.sum() > 100
        for backend in FAST:
            b = simulate_batch(sc, q0=q0s, strategy=strategy, backend=backend)
            assert np.array_equal(b.valid, ref.valid)
            loose = 0
            for i in np.flatnonzero(ref.valid):
                assert [c.as_dict() for c in b.crossings[i]] == [c.as_dict() for c in ref.crossings[i]], (strategy, i)
                worst = 0.0
                for k in METRIC_NAMES:
                    x, y = b.metrics[k][i], ref.metrics[k][i]
                    if isinstance(y, (float, np.floating)):
                        assert close(float(x), float(y), 1e-7 if strategy == "hold" else RTOL), (strategy, i, k, x, y)
                        worst = max(worst, 0.0 if math.isnan(y) else abs(x - y) / max(1.0, abs(y)))
                    else:
                        assert x == y, (strategy, i, k)
                loose += worst > RTOL
            assert loose <= 0.02 * ref.valid.sum(), (strategy, loose)
        for i in np.flatnonzero(ref.valid)[:8]:  # a few single runs on the fast backend
            r = run_sampled(sc.replace(q0=sc.q0 + np.radians(dq[i])), strategy)
            assert r.outcome == ref.metrics["outcome"][i] and r.frames == ref.metrics["frames"][i]
    assert scenario_kernel(sc).columns is not None  # the batches above ran the C column loop


def test_the_start_that_left_the_image_a_frame_apart_now_leaves_it_on_the_same_frame():
    """The start the old test admitted (camera-frame hold, the old paper-5.1 start plus
    ``draw_perturbations(sc, 60, 0, 5)[3]``): the compiled loop left the image at frame 32,
    the reference at 33. The kernel's law solved the normal equations (error κ(L̂)²ε) where
    the reference uses the SVD, a twist ~1e-12 apart (held through every OFF span), and the
    open-loop hold through the damped zone of a singularity multiplies a difference by up to
    30 a frame; with one step of iterative refinement the twists are ~1e-14 apart and every
    backend leaves on the same frame with the same crossings. (The trajectory stays this
    sensitive: its final error differs by about a pixel.) The ideal arm: under the PA-10's
    speed limits this start converges."""
    sc = load_scenario("paper-5.1").replace(hold_frame="camera", limits=False)
    s = sc.replace(q0=np.radians(FIRST_51_Q0_DEG) + np.radians(draw_perturbations(sc, 60, 0, 5)[3]))
    ref = run_sampled(s, "hold", backend="reference")
    assert (ref.outcome, ref.frames) == ("feature_left_image", 33)
    for backend in FAST:
        r = run_sampled(s, "hold", backend=backend)
        assert (r.outcome, r.frames, list(r.mode)) == (ref.outcome, ref.frames, list(ref.mode))
        assert crossing_list(r) == crossing_list(ref)


# --------------------------------------------------------------------- backend=
def test_backend_names_and_refusals():
    sc = load_scenario("paper-5.2")
    with pytest.raises(ModelError, match="backend: got 'gpu'; allowed: one of auto, compiled, vm, reference"):
        run_sampled(sc, "hold", backend="gpu")
    from ebvs_hybrid.hybrid.modes import Mode, Strategy
    from ebvs_hybrid.hybrid.strategies import REGISTRY, StrategyPlugin, register

    @dataclasses.dataclass(frozen=True)
    class Peek(StrategyPlugin):  # OFF_HOLD with a view of its own: the reference backends only
        def view(self, aut, d, t, obs):
            return aut.measured_view(obs)

    register(Peek("peek", Mode.OFF_HOLD, "peek", "k"))
    try:
        assert not CompiledBackend.covers(sc, "peek")
        with pytest.raises(
            ModelError, match="backend: got 'vm'; allowed: a backend that covers this run \\(.*strategy peek"
        ):
            run_sampled(sc, "peek", backend="vm")
        assert run_sampled(sc, "peek", backend="auto").frames == run_sampled(sc, "peek", backend="reference").frames
    finally:
        REGISTRY.pop("peek")
        Strategy._members.pop("peek")
        delattr(Strategy, "PEEK")
    with pytest.raises(ModelError, match="backend"):  # the continuous engine's backends: auto, reference, compiled
        ebvs_hybrid.simulate(sc, "hold", engine="continuous", backend="vm")
    r = ebvs_hybrid.simulate(sc, "hold", engine="sampled", backend="reference")
    assert r.outcome == "converged"


def test_a_user_plugin_is_covered_by_its_flows_not_its_name():
    """Coverage is by the flows a plug-in declares (engines/compiled_coverage.py): another
    ``Hold`` under another name is compiled, and is ``hold`` (a plug-in with its own reset:
    tests/test_compiled_coverage.py)."""
    from ebvs_hybrid.hybrid.modes import Strategy
    from ebvs_hybrid.hybrid.strategies import REGISTRY, register
    from ebvs_hybrid.hybrid.strategies.hold import HOLD, Hold

    register(Hold("hold-again", HOLD.off_mode, "hold again", "k"))
    try:
        sc = load_scenario("paper-5.2")
        assert CompiledBackend.covers(sc, "hold-again") and CompiledBackend.covers(sc, "hold")
        a, b = run_sampled(sc, "hold-again"), run_sampled(sc, "hold", backend="reference")
        assert a.frames == b.frames and crossing_list(a) == crossing_list(b)
        assert np.array_equal(a.q, run_sampled(sc, "hold").q)
    finally:
        REGISTRY.pop("hold-again")
        Strategy._members.pop("hold-again")


def test_the_compiled_margins_are_the_automatons_in_faults_order():
    """Each row of the compiled backend's margins is the automaton's margin of that fault
    (the singularity's a certified positive stand-in, or the exact one)."""
    from ebvs_hybrid.engines.sampled.runs import RunStates
    from ebvs_hybrid.hybrid.automaton import Automaton

    sc = load_scenario("paper-5.1")
    aut = Automaton(sc, "ibvs")
    rng = np.random.default_rng(2)
    q0s = sc.q0[None] + rng.normal(0, 0.6, (200, 7))
    st = RunStates(aut, q0s)
    st.zr[:] = 0.9
    out = CompiledBackend(aut, st).evaluate(0.0)
    seen = set()
    for c in range(200):
        obs = aut.plant.observe(q0s[c])
        ref = aut.fault_margins(q0s[c], obs, z_retreat=0.9)
        if not np.all(np.isfinite(obs.uv)):
            continue
        for row in (0, 1, 2, 4):
            assert out.margins[row, c] == pytest.approx(ref[row], rel=1e-9, abs=1e-9)
        m3 = out.margins[3, c]
        assert np.sign(m3) == np.sign(ref[3]) and (m3 == 1.0 or m3 == pytest.approx(ref[3], abs=1e-12))
        seen |= {int(np.argmax(ref < 0)) for _ in [0] if np.any(ref < 0)}
    assert {1, 4} <= seen  # some starts out of the image, some retreated
