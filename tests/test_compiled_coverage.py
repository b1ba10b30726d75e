"""The compiled backends cover a strategy plug-in by the flows it declares
(ebvs_hybrid.engines.compiled_coverage), whatever its reset and image clock, which the drivers
apply for every backend: the trigger rules ``periodic``, ``threshold`` and ``self-triggered``
on both engines, a command delay on the sampled engine (and on the trigger rules' held
commands on the continuous one), a user's plug-in with ``OFF_HOLD`` and a reset of its own.
Each equals the reference on the paper scenarios and on random starts: the same outcome,
events (times to 1e-9 s), images processed and modes, the values to 1e-9."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from arcs import assert_same_arc
from test_backends import assert_same_run

import ebvs_hybrid
from ebvs_hybrid.analysis.sweep import draw_perturbations
from ebvs_hybrid.engines.compiled_coverage import KERNEL_FLOWS, strategy_not_covered
from ebvs_hybrid.engines.continuous.backends import select_model
from ebvs_hybrid.engines.continuous.backends import why_not as continuous_why_not
from ebvs_hybrid.engines.continuous.driver import run_continuous
from ebvs_hybrid.engines.sampled.backends import select_backend
from ebvs_hybrid.engines.sampled.batch import simulate_batch
from ebvs_hybrid.engines.sampled.driver import run_sampled
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.hybrid.automaton import Automaton
from ebvs_hybrid.hybrid.modes import Mode, Strategy
from ebvs_hybrid.hybrid.strategies import REGISTRY, Flow, StrategyPlugin, plugins, register
from ebvs_hybrid.hybrid.strategies.predict import Predict
from ebvs_hybrid.servo.uncertainty import Uncertainty

PAPER = ("paper-5.1", "paper-5.2")
TRIGGERS = ("periodic", "threshold", "self-triggered")
TOL = 1e-9


def _starts(name: str, n: int, seed: int = 5) -> list:
    """The scenario and ``n`` valid perturbed starts of it (the sweep's draws)."""
    sc = ebvs_hybrid.load_scenario(name)
    out = [sc]
    for dq in draw_perturbations(sc, 4 * n, seed, 1.0):
        try:
            out.append(sc.replace(q0=sc.q0 + np.radians(dq)))
        except ModelError:
            continue
        if len(out) == n + 1:
            return out
    raise AssertionError("too few valid starts")


def _same_frames(a, b):
    """Sampled runs: the same frames, modes, crossings and metrics, the values to 1e-9."""
    assert_same_run(a, b)
    for x, y in ((a.q, b.q), (a.twist, b.twist), (a.features, b.features)):
        np.testing.assert_allclose(x, y, rtol=0, atol=TOL)


# ------------------------------------------------------------------ what is covered
def test_coverage_follows_the_flows_each_plugin_declares():
    covered = {p.name for p in plugins() if strategy_not_covered(p.name) is None}
    assert covered == {p.name for p in plugins()}  # every built-in strategy
    for p in plugins():
        assert (p.name in covered) == (p.flows() <= KERNEL_FLOWS)
    assert ebvs_hybrid.hybrid.strategies.plugin("predict").flows() == {Flow.IBVS, Flow.STRAIGHT_PATH}
    assert ebvs_hybrid.hybrid.strategies.plugin("odometry").flows() == {Flow.IBVS, Flow.ODOMETRY}
    assert ebvs_hybrid.hybrid.strategies.plugin("predict-fov").flows() == {Flow.IBVS, Flow.PLANNED_PATH}
    sc = ebvs_hybrid.load_scenario("paper-5.1")
    for name in covered:
        assert select_backend("auto", sc, name).name == "compiled"
        assert select_model("auto", Automaton(sc, name)).name == "compiled"


def test_an_off_flow_of_another_mode_is_a_one_line_error():
    with pytest.raises(ModelError) as exc:
        StrategyPlugin("x", Mode.OFF_HOLD, "x", "k", off_flow=Flow.STRAIGHT_PATH)
    assert str(exc.value) == "off_flow: got 'straight-path'; allowed: for off_mode OFF_HOLD: held-twist, own-view"


@dataclass(frozen=True)
class _Peek(StrategyPlugin):
    """OFF_HOLD with a view of its own (the law on the true image): not the held twist."""

    def view(self, aut, d, t, obs):
        return aut.measured_view(obs)


def test_a_hold_with_a_view_of_its_own_flows_on_its_own_view():
    assert _Peek("peek", Mode.OFF_HOLD, "peek", "k").flows() == {Flow.IBVS, Flow.OWN_VIEW}


# ------------------------------------------------------------------ sampled engine
@pytest.mark.parametrize("strategy", TRIGGERS)
@pytest.mark.parametrize("name", PAPER)
def test_trigger_rules_on_the_sampled_engine(name, strategy):
    """The paper start and three random ones: compiled and vm are the reference."""
    for sc in _starts(name, 3):
        ref = run_sampled(sc, strategy, backend="reference")
        for backend in ("compiled", "vm"):
            _same_frames(run_sampled(sc, strategy, backend=backend), ref)
    assert select_backend("auto", sc, strategy).name == "compiled"


def _assert_batches_agree(ref, fast):
    """Two batches of the same starts: the same valid runs, metrics (floats to TOL) and crossings."""
    assert np.array_equal(ref.valid, fast.valid) and ref.valid.all()
    for key, v in ref.metrics.items():
        if v.dtype.kind == "f":
            np.testing.assert_allclose(fast.metrics[key], v, rtol=TOL, atol=TOL, err_msg=key)
        else:
            assert np.array_equal(fast.metrics[key], v), key
    assert [list(c) for c in fast.crossings] == [list(c) for c in ref.crossings]


@pytest.mark.parametrize(
    "timing",
    [dict(delay_s=0.04), dict(delay_s=0.05, processing_s=0.01), dict(processing_px_s=2e-7, roi_margin_px=10.0)],
    ids=["one-frame", "fraction", "roi"],
)
@pytest.mark.parametrize("strategy", ["ibvs", "hold", "predict", "periodic", "self-triggered"])
def test_a_command_delay_on_the_sampled_engine(paper52, strategy, timing):
    """A delay or processing time is the single-run driver's queue of commands: every backend."""
    sc = paper52.replace(**timing)
    ref = run_sampled(sc, strategy, backend="reference")
    _same_frames(run_sampled(sc, strategy, backend="compiled"), ref)
    assert select_backend("auto", sc, strategy).name == "compiled"


@pytest.mark.parametrize("strategy", TRIGGERS)
def test_batches_of_trigger_rules(strategy):
    """simulate_batch drives the trigger rules' image clocks over arrays (image_clocks.py), on
    every backend: the reference batch's metrics and crossings, and the single runs'."""
    sc = ebvs_hybrid.load_scenario("paper-5.1")
    q0s = np.array([s.q0 for s in _starts("paper-5.1", 5, seed=9)])
    ref = simulate_batch(sc, q0=q0s, strategy=strategy, backend="reference")
    fast = simulate_batch(sc, q0=q0s, strategy=strategy, backend="compiled")
    _assert_batches_agree(ref, fast)
    for i, q0 in enumerate(q0s):
        one = run_sampled(sc.replace(q0=q0), strategy, backend="compiled")
        row = fast.run_metrics(i)
        for key, value in one.metrics.items():
            if key == "time_in_mode":
                for mode, x in value.items():
                    assert row[f"time_in_mode_{mode}"] == pytest.approx(x, abs=TOL), (i, mode)
            elif key in row and isinstance(value, float):
                assert row[key] == pytest.approx(value, abs=TOL, nan_ok=True), (i, key)
            elif key in row and key != "events":
                assert row[key] == value, (i, key)
        assert [c.as_dict() for c in fast.crossings[i]] == [c.as_dict() for c in one.crossings]


@pytest.mark.parametrize("strategy", TRIGGERS)
def test_batches_of_trigger_rules_with_options(paper52, strategy):
    """The image clocks with the reset run by run (switch smoothing), pixel noise: the batch
    is its single runs."""
    for sc in (paper52.replace(smooth_mu=10.0), paper52.replace(uncertainty=Uncertainty(pixel_noise_px=0.5))):
        q0s = np.array([s.q0 for s in _starts("paper-5.2", 3, seed=12)])
        b = simulate_batch(sc, q0=q0s, strategy=strategy, backend="compiled")
        for i, q0 in enumerate(q0s):
            one = run_sampled(sc.replace(q0=q0), strategy, backend="compiled")
            assert (b.metrics["outcome"][i], b.metrics["frames"][i]) == (one.outcome, one.frames)
            assert b.metrics["images_processed"][i] == one.images_processed
            assert b.metrics["final_error_px"][i] == pytest.approx(one.metrics["final_error_px"], abs=TOL)
            assert [c.as_dict() for c in b.crossings[i]] == [c.as_dict() for c in one.crossings]


# ------------------------------------------------------------------------ odometry
ODOMETRY_OPTIONS = {
    "default": {},
    "hand-eye-error": dict(
        uncertainty=Uncertainty(emc_translation_error_m=(0.004, -0.002, 0.003), emc_rpy_error_deg=(1.0, -0.5, 0.8))
    ),
    "focal-depth-error": dict(uncertainty=Uncertainty(focal_error=0.05, depth_error=0.2)),
}


@pytest.mark.parametrize("option", ODOMETRY_OPTIONS)
@pytest.mark.parametrize("name", PAPER)
def test_odometry_on_the_sampled_engine(name, option):
    """The law on servo.odometry's prediction (the estimate its reset leaves, the kernel's input
    pe): the paper start and random ones, compiled and vm against the reference."""
    for i, sc in enumerate(_starts(name, 3 if option == "default" else 1)):
        sc = sc.replace(**ODOMETRY_OPTIONS[option])
        assert select_backend("auto", sc, "odometry").name == "compiled"
        ref = run_sampled(sc, "odometry", backend="reference")
        assert ref.metrics["time_in_mode"]["OFF_ODOMETRY"] > 0 or i > 0  # the paper start goes blind
        for backend in ("compiled", "vm"):
            _same_frames(run_sampled(sc, "odometry", backend=backend), ref)


def test_odometry_in_a_batch(paper51):
    """simulate_batch on the compiled kernel: the reference batch's metrics (OFF_ODOMETRY's time
    included) and crossings, and those of the single runs."""
    q0s = np.array([s.q0 for s in _starts("paper-5.1", 4, seed=6)])
    ref = simulate_batch(paper51, q0=q0s, strategy="odometry", backend="reference")
    fast = simulate_batch(paper51, q0=q0s, strategy="odometry", backend="compiled")
    _assert_batches_agree(ref, fast)
    assert np.nanmax(fast.metrics["time_in_mode_OFF_ODOMETRY"]) > 0
    for i, q0 in enumerate(q0s[:2]):
        one = run_sampled(paper51.replace(q0=q0), "odometry", backend="compiled")
        assert fast.metrics["outcome"][i] == one.outcome and fast.metrics["frames"][i] == one.frames


@pytest.mark.parametrize("option", ODOMETRY_OPTIONS)
@pytest.mark.parametrize("name", PAPER)
def test_odometry_on_the_continuous_engine(name, option):
    starts = _starts(name, 1) if option == "default" else [ebvs_hybrid.load_scenario(name)]
    for i, sc in enumerate(starts):
        sc = sc.replace(**ODOMETRY_OPTIONS[option])
        aut = Automaton(sc, "odometry")
        assert select_model("auto", aut).name == "compiled"
        ref = run_continuous(sc, "odometry", backend="reference")
        assert ref.metrics["time_in_mode"]["OFF_ODOMETRY"] > 0 or i > 0  # the paper start goes blind
        for fast in (
            run_continuous(sc, "odometry"),
            run_continuous(sc, "odometry", backend="compiled", integrator="solve_ivp"),
        ):
            assert_same_arc(ref, fast, aut)  # events located by root finding: their times to 1e-9
            assert fast.images_processed == ref.images_processed


# --------------------------------------------------------------------- predict-fov
@pytest.mark.parametrize("name", PAPER)
def test_predict_fov_on_both_engines(name):
    """The plan is the reset's (IPOPT, on every backend); the prediction along it the kernels'
    planned path: the paper start (on paper-5.1 the plan bends the path) and a random one."""
    for i, sc in enumerate(_starts(name, 1, seed=8)):
        ref = run_sampled(sc, "predict-fov", backend="reference")
        assert ref.metrics["time_in_mode"]["OFF_PREDICT"] > 0 or i > 0
        _same_frames(run_sampled(sc, "predict-fov", backend="compiled"), ref)
        aut = Automaton(sc, "predict-fov")
        cref = run_continuous(sc, "predict-fov", backend="reference")
        fast = run_continuous(sc, "predict-fov")
        assert_same_arc(cref, fast, aut)
        assert fast.images_processed == cref.images_processed
        for a, b in zip(fast.diagnostics["fov_plans"], cref.diagnostics["fov_plans"], strict=True):
            assert a["planned"] == b["planned"] and a["planned_margin_px"] == pytest.approx(b["planned_margin_px"])
    assert Automaton(sc, "predict-fov").plugin.off_flow is Flow.PLANNED_PATH


# ---------------------------------------------------------- a user's plug-in (docs/extending.md)
@dataclass(frozen=True)
class _Creep(StrategyPlugin):
    """docs/extending.md's worked example: half of the last command held while blind."""

    def enter(self, aut, d, t, resumed):
        return d.replace(mode=self.off_mode, t_entry=t, v_last=d.v_last if resumed else 0.5 * d.v_last)


@pytest.fixture
def creep():
    p = register(_Creep("creep", Mode.OFF_HOLD, "EBVS, half the last velocity", "tab:olive", "--"))
    yield p
    REGISTRY.pop("creep")
    Strategy._members.pop("creep")
    delattr(Strategy, "CREEP")


def test_a_user_plugin_on_the_held_twist_is_compiled_on_both_engines(creep, paper51):
    """Its flows are the kernels' (no view of its own); its reset is the drivers' to apply."""
    assert creep.flows() == {Flow.IBVS, Flow.HELD_TWIST} and continuous_why_not(paper51, "creep") is None
    ref = run_sampled(paper51, "creep", backend="reference")
    assert ref.metrics["time_in_mode"]["OFF_HOLD"] > 0
    _same_frames(run_sampled(paper51, "creep", backend="compiled"), ref)
    # the batch: its resets run by Automaton.enter (not the array form of hold's), on every backend
    q0s = np.array([s.q0 for s in _starts("paper-5.1", 3, seed=4)])
    batches = [simulate_batch(paper51, q0=q0s, strategy="creep", backend=b) for b in ("reference", "compiled")]
    for i, q0 in enumerate(q0s):
        one = run_sampled(paper51.replace(q0=q0), "creep", backend="reference")
        for b in batches:
            assert b.metrics["outcome"][i] == one.outcome and b.metrics["frames"][i] == one.frames
            assert abs(b.metrics["t_final"][i] - one.t_final) <= TOL
            assert [c.as_dict() for c in b.crossings[i]] == [c.as_dict() for c in one.crossings]
    aut = Automaton(paper51, "creep")
    assert_same_arc(run_continuous(paper51, "creep", backend="reference"), run_continuous(paper51, "creep"), aut)


@dataclass(frozen=True)
class _PredictLogged(Predict):
    """``predict`` with a reset of its own (it counts its entries): the straight path still."""

    def enter(self, aut, d, t, resumed):
        aut.plans.append(t)
        return super().enter(aut, d, t, resumed)


def test_a_straight_path_plugin_with_its_own_reset_in_a_batch(paper52):
    """Its resets run by Automaton.enter in the array driver (not predict's array form), and
    the compiled backend reads the path they leave: the batch is the single runs."""
    p = register(_PredictLogged("predict-logged", Mode.OFF_PREDICT, "p", "k", off_flow=Flow.STRAIGHT_PATH))
    try:
        assert strategy_not_covered(p.name) is None
        q0s = np.array([s.q0 for s in _starts("paper-5.2", 3, seed=2)])
        for backend in ("reference", "compiled"):
            b = simulate_batch(paper52, q0=q0s, strategy=p.name, backend=backend)
            for i, q0 in enumerate(q0s):
                one = run_sampled(paper52.replace(q0=q0), "predict", backend="reference")
                assert (b.metrics["outcome"][i], b.metrics["frames"][i]) == (one.outcome, one.frames)
                assert b.metrics["time_in_mode_OFF_PREDICT"][i] == pytest.approx(
                    one.metrics["time_in_mode"]["OFF_PREDICT"]
                )
                assert b.metrics["final_error_px"][i] == pytest.approx(one.metrics["final_error_px"], abs=TOL)
                assert [c.as_dict() for c in b.crossings[i]] == [c.as_dict() for c in one.crossings]
    finally:
        REGISTRY.pop(p.name)
        Strategy._members.pop(p.name)
        delattr(Strategy, "PREDICT_LOGGED")


# --------------------------------------------------------------- continuous engine
def _continuous_same(sc, strategy):
    """Reference / solve_ivp against compiled / rk45 (auto) and compiled / solve_ivp."""
    aut = Automaton(sc, strategy)
    assert select_model("auto", aut).name == "compiled"
    ref = run_continuous(sc, strategy, backend="reference")
    for fast in (
        run_continuous(sc, strategy),
        run_continuous(sc, strategy, backend="compiled", integrator="solve_ivp"),
    ):
        assert_same_arc(ref, fast, aut)
        assert fast.images_processed == ref.images_processed
        assert np.array_equal(fast.t[fast.mode == "ON"], ref.t[ref.mode == "ON"])  # the image instants, exactly


@pytest.mark.parametrize("strategy", TRIGGERS)
@pytest.mark.parametrize("name", PAPER)
def test_trigger_rules_on_the_continuous_engine(name, strategy):
    for sc in _starts(name, 1):
        _continuous_same(sc, strategy)


@pytest.mark.parametrize(
    "strategy, timing",
    [("periodic", dict(delay_s=0.04, processing_s=0.01)), ("self-triggered", dict(delay_s=0.05))],
)
def test_trigger_rules_with_a_delay_on_the_continuous_engine(paper52, strategy, timing):
    """The delayed activations of the held commands are the image clock's stops, on every model."""
    _continuous_same(paper52.replace(**timing), strategy)


# ------------------------------------------------------------------- scenario options
# Each option the kernels model, on both paper scenarios and both engines: compiled = reference.
OPTIONS = {
    "adaptive-gain": dict(adaptive_gain=(0.3, 0.08, 0.004)),
    "smoothing": dict(smooth_mu=10.0),
    "focal-depth-error": dict(uncertainty=Uncertainty(focal_error=0.05, depth_error=0.2)),
    "hand-eye-error": dict(
        uncertainty=Uncertainty(emc_translation_error_m=(0.004, -0.002, 0.003), emc_rpy_error_deg=(1.0, -0.5, 0.8))
    ),
}
SAMPLED_OPTIONS = {**OPTIONS, "pixel-noise": dict(uncertainty=Uncertainty(pixel_noise_px=0.5, noise_seed=3))}


def _moving(name):
    """The scenario ``name`` with the moving-target scenario's push (at 0.3 s on the paper ones)."""
    mt = ebvs_hybrid.load_scenario("moving-target")
    if name == "moving-target":
        return mt
    return ebvs_hybrid.load_scenario(name).replace(target_motion_spec=dict(mt.target_motion_spec, push_time_s=0.3))


@pytest.mark.parametrize("strategy", ["ibvs", "hold", "predict", "periodic"])
@pytest.mark.parametrize("name", ("moving-target",) + PAPER)
def test_a_moving_target_on_the_sampled_engine(name, strategy):
    """wMo(t) P_o is an input of each frame (the same for every run): the single run and a batch."""
    sc = _moving(name)
    assert select_backend("auto", sc, strategy).name == "compiled"
    ref = run_sampled(sc, strategy, backend="reference")
    for backend in ("compiled", "vm"):
        _same_frames(run_sampled(sc, strategy, backend=backend), ref)
    q0s = np.array([s.q0 for s in _starts(name, 2, seed=3)])
    a, b = (simulate_batch(sc, q0=q0s, strategy=strategy, backend=k) for k in ("reference", "compiled"))
    for key, v in a.metrics.items():
        if v.dtype.kind == "f":
            np.testing.assert_allclose(b.metrics[key], v, rtol=TOL, atol=TOL, err_msg=key)
        else:
            assert np.array_equal(b.metrics[key], v), key


@pytest.mark.parametrize("strategy", ["ibvs", "hold", "predict"])
@pytest.mark.parametrize("name", PAPER)
@pytest.mark.parametrize("option", SAMPLED_OPTIONS)
def test_scenario_options_on_the_sampled_engine(option, name, strategy):
    sc = ebvs_hybrid.load_scenario(name).replace(**SAMPLED_OPTIONS[option])
    assert select_backend("auto", sc, strategy).name == "compiled"
    ref = run_sampled(sc, strategy, backend="reference")
    _same_frames(run_sampled(sc, strategy, backend="compiled"), ref)


@pytest.mark.parametrize("strategy", ["hold", "predict"])
@pytest.mark.parametrize("name", PAPER)
@pytest.mark.parametrize("option", OPTIONS)
def test_scenario_options_on_the_continuous_engine(option, name, strategy):
    """The arcs agree (events located by root finding: their times to 1e-9, not bit for bit)."""
    sc = ebvs_hybrid.load_scenario(name).replace(**OPTIONS[option])
    aut = Automaton(sc, strategy)
    assert select_model("auto", aut).name == "compiled"
    ref = run_continuous(sc, strategy, backend="reference")
    fast = run_continuous(sc, strategy)
    assert_same_arc(ref, fast, aut)
    assert fast.images_processed == ref.images_processed
