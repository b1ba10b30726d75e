"""The continuous engine's backends and integrators give one arc.

``backend="reference"`` (the automaton's numpy functions) with ``solve_ivp`` is the arc of
record; ``backend="compiled"`` (the compiled kernel) with the engine's own RK45 loop is the
default where it covers the run. Every pair is held together by
:func:`arcs.assert_same_arc`: the same events (feature, region, direction, j, event flag)
and outcome, event times and the final time to 1e-9 s, the metrics, the same samples, and
the arc's joints and twists to 1e-9 (pixels to 1e-6) *at the same times* (sample times
move by up to ~1e-7 s, module docstring of ``tests/arcs.py``). On every shipped scenario ×
built-in strategy and on 20 random starts; the fallbacks (near a singularity, a singular
``L̂ᵀL̂``, non-finite values) on the starts of ``tests/test_outcomes.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from arcs import assert_same_arc, assert_same_model
from helpers import random_starts

import ebvs_hybrid
from ebvs_hybrid import ModelError, load_scenario
from ebvs_hybrid.analysis.sweep_rows import run_one
from ebvs_hybrid.engines.codegen.flow_kernel import ContinuousSpec
from ebvs_hybrid.engines.codegen.flow_library import continuous_kernel
from ebvs_hybrid.engines.continuous.backends import why_not
from ebvs_hybrid.engines.continuous.driver import run_continuous
from ebvs_hybrid.hybrid.automaton import Automaton
from ebvs_hybrid.hybrid.modes import Mode, Strategy
from ebvs_hybrid.hybrid.strategies import REGISTRY, StrategyPlugin, register
from ebvs_hybrid.hybrid.wake import WAKE_REGION
from ebvs_hybrid.jit.runtime import jit_enabled
from ebvs_hybrid.model.sensor import SensorModel
from ebvs_hybrid.servo.uncertainty import Uncertainty

SCENARIOS = ("paper-5.1", "paper-5.2", "zeno-edge", "moving-target")
STRATEGIES = ("ibvs", "hold", "predict", "odometry", "predict-fov")


def _runs(sc, st):
    """``(reference / solve_ivp, compiled / rk45, compiled / solve_ivp)``."""
    return (
        run_continuous(sc, st, backend="reference"),
        run_continuous(sc, st),
        run_continuous(sc, st, backend="compiled", integrator="solve_ivp"),
    )


# The paper scenarios on the flow library compiled by the C compiler, the others on the VM
# (the same traced function: tests/conftest.py).
ON_C = [pytest.param(n, marks=pytest.mark.compiled_c) if n.startswith("paper") else n for n in SCENARIOS]


@pytest.mark.parametrize("strategy", STRATEGIES)
@pytest.mark.parametrize("name", ON_C)
def test_every_shipped_scenario_and_strategy(name, strategy):
    sc = ebvs_hybrid.load_scenario(name)
    aut = Automaton(sc, strategy)
    ref = run_continuous(sc, strategy, backend="reference")
    # The engine's own RK45 loop is solve_ivp's integrator, on any model.
    assert_same_arc(ref, run_continuous(sc, strategy, backend="reference", integrator="rk45"), aut)
    assert why_not(sc, strategy) is None
    fast, ivp = (
        run_continuous(sc, strategy),
        run_continuous(sc, strategy, backend="compiled", integrator="solve_ivp"),
    )
    assert_same_model(ref, fast, sc, aut)
    assert_same_model(ivp, fast, sc, aut)
    kind = continuous_kernel(ContinuousSpec.from_automaton(aut)).step_fn.class_name()
    assert kind == ("External" if jit_enabled() else "SXFunction")  # the C library where it is asked for


# coverage_count's options on the moving target, each with the strategies that read it (one
# compiled kernel per flow, path and smoothing: five in all, three shared with the test above)
MOVING_OPTIONS = [
    (st, {})
    for st in REGISTRY
    if st not in STRATEGIES  # the trigger rules (ibvs & co. above)
] + [
    ("hold", {"hold_frame": "camera"}),
    ("ibvs", {"hold_frame": "camera"}),
    ("predict", {"prediction_path": "camera-line"}),
    ("hold", {"smooth_mu": 10.0}),
    ("periodic", {"delay_s": 0.04}),
    ("self-triggered", {"delay_s": 0.04}),
]


@pytest.mark.parametrize("strategy, change", MOVING_OPTIONS, ids=[f"{s}-{list(c) or ''}" for s, c in MOVING_OPTIONS])
def test_the_moving_target_with_every_strategy_and_option(strategy, change):
    """The compiled model on the moving target (its plate's pose an input at each evaluation
    time: flow_kernel.target_slot) with the strategies and options of
    analysis/coverage_count.py not run above, to t = 1.5 s (the plate stops at 0.34 s)."""
    sc = ebvs_hybrid.load_scenario("moving-target").replace(t_max=1.5, **change)
    assert why_not(sc, strategy) is None
    ref = run_continuous(sc, strategy, backend="reference")
    assert_same_model(ref, run_continuous(sc, strategy, backend="compiled"), sc, Automaton(sc, strategy))


STARTS = [(name, i) for name in ("paper-5.1", "paper-5.2") for i in range(10)]
_STARTS: dict = {}


@pytest.mark.parametrize("name, i", STARTS)
def test_random_starts(name, i):
    """20 perturbed starts (the sweep's draws, seed 11), each with ibvs, hold and predict."""
    if name not in _STARTS:
        _STARTS[name] = random_starts(name, 10)
    sc = _STARTS[name][i]
    for st in ("ibvs", "hold", "predict"):
        ref, fast, ivp = _runs(sc, st)
        aut = Automaton(sc, st)
        # A step across the speed limits' kink (the saturation's max switching joints) leaves
        # the step-size control sensitive to rounding: where the run saturates, its sample
        # times agree to 1e-5 s; its events, joints and metrics still to 1e-9.
        t_tol = 1e-5 if ref.metrics["saturated_time_s"] > 0 else 1e-6
        assert_same_arc(ref, fast, aut, t_tol=t_tol)
        assert_same_arc(ivp, fast, aut, t_tol=t_tol)


@pytest.mark.parametrize(
    "outcome",
    [
        "timeout",
        "joint_limit",
        "singularity",
        "feature_left_image",
        "point_behind_camera",
        "camera_retreat",
        "local_minimum",
        "vvs_failure",
        "zeno",
    ],
)
def test_every_outcome_start(outcome):
    """The starts that end each way (tests/test_outcomes.py): faults located by events, the
    damped rates near a singularity (the kernel's fallback), VVS failing at a reset."""
    from test_outcomes import scenario

    sc, st = scenario(outcome)
    assert why_not(sc, st) is None
    ref, fast, ivp = _runs(sc, st)
    assert ref.outcome == outcome
    aut = Automaton(sc, st)
    assert_same_arc(ref, fast, aut)
    assert_same_arc(ivp, fast, aut)


@pytest.mark.parametrize(
    "variant", ["hysteresis", "no-dwell", "mean", "desired", "camera-line", "camera-hold", "dop853"]
)
def test_model_variants(paper51, variant):
    """Options the compiled model covers: hysteresis, no dwell, the three L̂, both blind
    paths, both held frames; another solve_ivp method (the compiled model under solve_ivp)."""
    sc, kw = paper51, {}
    if variant == "hysteresis":
        sc = sc.replace(hysteresis_px=4.0)
    elif variant == "no-dwell":
        sc = sc.replace(min_dwell=0.0, t_max=5.0)
    elif variant in ("mean", "desired"):
        sc = sc.replace(interaction=variant)
    elif variant == "camera-line":
        sc = sc.replace(prediction_path="camera-line")
    elif variant == "camera-hold":
        sc = sc.replace(hold_frame="camera")
    else:  # on the ideal arm: an 8th-order error estimate across the speed limits' kink is
        # decided by rounding (the steps, not the arc, then differ)
        sc, kw = sc.replace(limits=False), dict(method="DOP853", rtol=1e-10, atol=1e-12)
    for st in ("hold", "predict"):
        ref = run_continuous(sc, st, backend="reference", **kw)
        fast = run_continuous(sc, st, **kw)
        if variant == "no-dwell" and ref.outcome == "zeno":
            assert_same_until_chattering(ref, fast)
        else:
            assert_same_arc(ref, fast, Automaton(sc, st))


@pytest.mark.parametrize("strategy", ["hold", "predict", "odometry"])
def test_a_wake_run_is_one_arc_on_both_models(strategy):
    """The event camera's wake guard on the compiled kernel (its ``wake``, ``gap`` and ``Aw``
    outputs) and on the reference functions: a static target whose controller has its
    hand-eye 1 cm off (its belief drifts as the arm moves: a wake at 2 px), to 1e-9, on both
    integrators (the engine's RK45 loop watches the margin at its step ends and scans it)."""
    sc = load_scenario("paper-5.2").replace(
        t_max=1.5,
        sensor=SensorModel(kind="event-camera", wake_px=2.0),
        uncertainty=Uncertainty(emc_translation_error_m=(0.01, 0.0, 0.0)),
    )
    assert why_not(sc, strategy) is None  # coverage by the spec's wake guard, not by a list
    ref, fast, comp_ivp = _runs(sc, strategy)
    assert any(c.region == WAKE_REGION for c in ref.crossings)
    aut = Automaton(sc, strategy)
    assert_same_arc(ref, fast, aut)
    assert_same_arc(ref, comp_ivp, aut)
    assert_same_arc(ref, run_continuous(sc, strategy, backend="reference", integrator="rk45"), aut)


def assert_same_until_chattering(a, b):
    """Two Zeno arcs: the same outcome and the same crossings up to the first zero-length visit
    (two crossings within 1e-12 s). A sliding mode's continuation from there is decided by
    rounding (which feature the held command pushes over the band edge first), not by the
    model, so two backends that differ by 1e-16 may chatter differently after it."""
    assert a.outcome == b.outcome == "zeno"
    ta = [c.t for c in a.crossings]
    k = next((i for i in range(1, len(ta)) if ta[i] - ta[i - 1] < 1e-12), len(ta))
    assert k >= 2, "the arc chatters from its first crossing"
    key = lambda r: [(c.feature, c.region, c.direction, c.event) for c in r.crossings[: k + 1]]
    assert key(a) == key(b)
    np.testing.assert_allclose(ta[: k + 1], [c.t for c in b.crossings[: k + 1]], rtol=0, atol=1e-9)


@dataclass(frozen=True)
class _HalfHold(StrategyPlugin):
    """A plug-in with the hold flow but its own reset (half the last command)."""

    def enter(self, aut, d, t, resumed):
        return d.replace(mode=self.off_mode, t_entry=t, v_last=d.v_last if resumed else 0.5 * d.v_last)


@pytest.fixture
def half_hold():
    p = register(_HalfHold("half-hold", Mode.OFF_HOLD, "half hold", "tab:olive"))
    yield p
    REGISTRY.pop("half-hold")
    Strategy._members.pop("half-hold")
    delattr(Strategy, "HALF_HOLD")


def test_a_plugin_with_a_builtin_flow_is_compiled(half_hold, paper51):
    """Coverage is by the flows a plug-in declares, not by its name: the held twist with a
    reset of its own (the driver applies it and writes the state into the kernel)."""
    sc = paper51.replace(hold_frame="camera")
    assert why_not(sc, "half-hold") is None
    ref = run_continuous(sc, "half-hold", backend="reference")
    assert ref.outcome == "converged" and ref.metrics["time_in_mode"]["OFF_HOLD"] > 0
    assert_same_arc(ref, run_continuous(sc, "half-hold", backend="compiled"), Automaton(sc, "half-hold"))


@pytest.mark.parametrize("strategy", ["ibvs", "hold"])
def test_pixel_noise(paper51, strategy):
    """Each frame's draw (FrameNoise, piecewise constant in t) an input at each evaluation
    time (flow_kernel.noise_slot): the stages on either side of a frame boundary see the
    draws the reference sees, so the arcs agree sample by sample."""
    sc = paper51.replace(uncertainty=Uncertainty(pixel_noise_px=0.5), t_max=0.6)
    assert why_not(sc, strategy) is None
    ref = run_continuous(sc, strategy, backend="reference")
    assert_same_arc(ref, run_continuous(sc, strategy, backend="compiled"), Automaton(sc, strategy))
    assert not np.array_equal(ref.q, run_continuous(paper51.replace(t_max=0.6), strategy, backend="reference").q)


def test_the_servo_with_the_acceleration_limit_on_every_model_and_integrator():
    """paper-5.1/hold with a 20 ms servo lag and the acceleration limit (issue 20): the state
    ``y = [q; w]`` on the compiled kernel (rk45's fused step and solve_ivp) and on the
    reference model (solve_ivp and rk45) gives one arc: outcome, events, metrics, final
    joints and rates. The limit's clip makes ``ẇ`` only continuous, so the RK45 step control
    is rounding-sensitive where a joint's clip switches (as on a moving target,
    :func:`arcs.assert_same_ends`): the reference itself, started one ulp away, ends 4e-8 s
    off; the models agree as closely (4.9e-8 s, final joints 6e-10 rad)."""
    from arcs import assert_same_ends

    sc = load_scenario("paper-5.1").replace(lag_s=0.02, acceleration=True)
    assert why_not(sc, "hold") is None
    ref, fast, ivp = _runs(sc, "hold")
    own = run_continuous(sc, "hold", backend="reference", integrator="rk45")
    assert ref.converged and len(ref.events) == 6
    for r in (fast, ivp, own):
        assert_same_ends(ref, r)
        np.testing.assert_allclose(r.extra["joint_rate"][-1], ref.extra["joint_rate"][-1], rtol=0, atol=1e-7)


def test_bad_backend_and_integrator(paper51):
    with pytest.raises(ModelError, match=r"^backend: "):
        ebvs_hybrid.simulate(paper51, engine="continuous", backend="vm")
    with pytest.raises(ModelError, match=r"^integrator: "):
        run_continuous(paper51, "hold", integrator="euler")
    with pytest.raises(ModelError, match=r"^integrator: "):
        run_continuous(paper51, "hold", integrator="rk45", method="DOP853")


def test_a_continuous_sweep_runs_in_batch_tasks_with_the_rows_of_single_runs(tmp_path, monkeypatch):
    """``ebvs sweep --engine continuous``: chunks of runs through the same executor and
    journal; the file is the single runs' (run_one), byte for byte, and a journal cut short
    in the middle of a chunk (a killed sweep) resumes to the same file."""
    from ebvs_hybrid.analysis import sweep as sweep_mod
    from ebvs_hybrid.analysis.sweep_files import write_results
    from ebvs_hybrid.analysis.sweep_stream import chunk_tasks
    from ebvs_hybrid.scenario.perturbation import draw_valid_perturbations

    sc = load_scenario("paper-5.2")
    q0s = sc.q0 + np.radians(draw_valid_perturbations("paper-5.2", 40, 3).dq)  # the sweep's starts
    tasks = list(chunk_tasks("paper-5.2", 40, ["ibvs", "hold"], "continuous", "auto", False, None, 3, 1.0))
    assert [(t[2], t[3]) for t in tasks] == [(a, a + 5) for a in range(0, 40, 5)]
    ex = sweep_mod.LocalExecutor(1)
    a, b, c = tmp_path / "batch.csv", tmp_path / "single.csv", tmp_path / "resumed.csv"
    rows = sweep_mod.sweep("paper-5.2", 40, 3, "ibvs,hold", a, ex, progress=False, engine="continuous")
    single = [run_one("paper-5.2", i, q0s[i], s, "continuous") for i in range(40) for s in ("ibvs", "hold")]
    write_results(single, b)
    assert a.read_bytes() == b.read_bytes() and len(rows) == 80
    lines = a.read_text().splitlines(keepends=True)

    def killed(*args):
        raise KeyboardInterrupt

    with monkeypatch.context() as m, pytest.raises(KeyboardInterrupt):  # a journal with no rows yet
        m.setattr(sweep_mod, "_stream", killed)
        sweep_mod.sweep("paper-5.2", 40, 3, "ibvs,hold", c, ex, progress=False, engine="continuous")
    with open(sweep_mod.journal_path(c), "a") as fh:  # 29 whole rows (chunk 2 begun) and a row cut short
        fh.write("".join(lines[1:30]) + lines[30][:17])
    sweep_mod.sweep("paper-5.2", 40, 3, "ibvs,hold", c, ex, progress=False, engine="continuous", resume=True)
    assert c.read_bytes() == a.read_bytes()


def test_runs_in_two_threads_at_once_equal_the_runs_one_after_the_other():
    # A kernel's bound buffers are its thread's (a dask worker runs tasks in several threads):
    # shared, the two runs rebound each other's buffers (ibvs failed in brentq, hold's t_final moved).
    import threading

    sc = ebvs_hybrid.load_scenario("paper-5.1")
    pair = ("hold", "ibvs")
    alone = {s: ebvs_hybrid.simulate(sc, strategy=s, engine="continuous", backend="compiled") for s in pair}
    got: dict = {}
    start = threading.Barrier(2)

    def run(s):
        start.wait()
        got[s] = [ebvs_hybrid.simulate(sc, strategy=s, engine="continuous", backend="compiled") for _ in range(1)]

    threads = [threading.Thread(target=run, args=(s,)) for s in pair]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for s in pair:
        (r,) = got[s]
        assert (r.t_final, r.metrics["n_events"]) == (alone[s].t_final, alone[s].metrics["n_events"])
