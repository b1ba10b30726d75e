"""Every way a run can end, on both engines, from real scenarios (issue 5).

Each numerical fault ends the run with its :class:`~ebvs_hybrid.Outcome` and the time it
happened; nothing raises from inside an engine. The sampled engine is checked in both its
implementations: the fast loop (a compiled kernel) and the reference loop. The starts are built from the paper-5.1
scenario (``load_scenario("paper-5.1").replace(...)``, with its first start, camera-frame
hold and the default dwell pinned: :data:`SC`):

=====================  ======================================================================
outcome                how it is driven
=====================  ======================================================================
converged              paper-5.1 as shipped
timeout                paper-5.1 with ``t_max = 1 s`` (still moving)
joint_limit            joint 7 started at 250° (limit 255°): IBVS turns it the short way, past the limit
singularity            a sweep start (``draw_perturbations(sc, 60, 0, 5)[15]``) that hold drives singular
feature_left_image     ibvs with the constant ``L̂ = L(s*)`` on a 300 px square and the camera
                       turned 60° about its axis: the features' curved paths leave the image
point_behind_camera    a small target 5 cm away, the camera turned 180° about its axis, the
                       constant ``L̂ = L(s*)``: IBVS drives it forward into the target plane
camera_retreat         the same turn with ``L̂ = L(s)``: Chaumette's pure retreat
local_minimum          predict with ``β = 0.05 s``: the prediction reaches ``s*`` long before
                       the camera, the command dies out with every feature still in OFF
vvs_failure            predict with the camera turned 170°: VVS from the goal pose fails
zeno                   zeno-edge without dwell; the sampled loop's chattering (a switch at
                       consecutive frames) with the detector set to 2 jumps in 50 ms
non_finite_state       a start with NaN joints; a controller that returns NaN from t = 0.5 s
                       (fault injection on ``Automaton.command``)
=====================  ======================================================================
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import ZENO_EDGE_IDEAL_Q0_DEG

import ebvs_hybrid
from ebvs_hybrid import Outcome, load_scenario
from ebvs_hybrid.analysis.sweep import draw_perturbations
from ebvs_hybrid.errors import VVSError
from ebvs_hybrid.hybrid.automaton import SIGMA_SINGULAR, Z_MIN, Automaton
from ebvs_hybrid.servo.plant import Plant

ENGINES = ["sampled", "continuous"]
# The sampled engine has a fast loop (a compiled kernel, used where it covers the scenario)
# and the reference loop written from the automaton: each outcome is checked on both.
VARIANTS = ["sampled", "sampled-reference", "continuous", "continuous-reference"]


def run(sc, strategy, variant, q0=None):
    if variant == "sampled-reference":
        from ebvs_hybrid.engines.sampled.driver import run_sampled_reference

        return run_sampled_reference(sc, strategy, q0=q0)
    if variant == "continuous-reference":
        return ebvs_hybrid.simulate(sc, strategy=strategy, engine="continuous", q0=q0, backend="reference")
    return ebvs_hybrid.simulate(sc, strategy=strategy, engine=variant, q0=q0)


# The outcome starts were found on paper-5.1's first start, camera-frame hold and the default
# dwell, with the ideal arm (before the PA-10's speed limits); they are pinned here so that
# a new paper start or the limits do not move them.
SC = load_scenario("paper-5.1").replace(
    q0=np.radians([13.3791, 29.2001, -12.9575, 69.7261, -13.3051, 79.1201, 59.7273]),
    hold_frame="camera",
    min_dwell=None,
    limits=False,
)


def _square(half: float) -> np.ndarray:
    """Four desired points on a square centred on the principal point."""
    c = np.array([SC.camera.cx, SC.camera.cy])
    return np.array([c + [-half, -half], c + [half, -half], c + [half, half], c + [-half, half]]).T


def _turned(deg: float) -> np.ndarray:
    """The desired joints with the last joint (the optical axis) turned by ``deg``."""
    q = SC.q_star.copy()
    q[6] += np.radians(deg)
    return q


def scenario(outcome: str):
    """The scenario and strategy that end with ``outcome`` (see the module docstring)."""
    if outcome == "converged":
        return SC, "hold"
    if outcome == "timeout":
        return SC.replace(t_max=1.0), "hold"
    if outcome == "joint_limit":
        q = SC.q0.copy()
        q[6] = np.radians(250.0)
        return SC.replace(q0=q, t_max=2.0), "hold"
    if outcome == "singularity":
        dq = draw_perturbations(SC, 60, 0, scale=5.0)[15]
        return SC.replace(q0=SC.q0 + np.radians(dq), t_max=2.0), "hold"
    if outcome == "feature_left_image":
        return SC.replace(s_star=_square(150), q0=_turned(60), interaction="desired", t_max=3.0), "ibvs"
    if outcome == "point_behind_camera":
        return SC.replace(s_star=_square(25), Z_star=0.05, q0=_turned(180), interaction="desired", t_max=2.0), "ibvs"
    if outcome == "camera_retreat":
        return SC.replace(s_star=_square(60), Z_star=0.05, q0=_turned(180), t_max=2.0), "ibvs"
    if outcome == "local_minimum":
        return load_scenario("paper-5.2").replace(beta=0.05, t_max=2.0), "predict"
    if outcome == "vvs_failure":
        return SC.replace(q0=_turned(170), t_max=2.0), "predict"
    if outcome == "zeno":
        z = load_scenario("zeno-edge").replace(q0=np.radians(ZENO_EDGE_IDEAL_Q0_DEG), limits=False)
        return z.replace(min_dwell=0.0, zeno_jumps=2, zeno_window=0.05, t_max=3.0), "hold"
    raise KeyError(outcome)


FAULT_INDEX = {
    "point_behind_camera": 0,
    "feature_left_image": 1,
    "joint_limit": 2,
    "singularity": 3,
    "camera_retreat": 4,
}


def _margins(sc, q):
    """The fault margins (automaton order) of the state ``q``."""
    aut = Automaton(sc, "ibvs")
    return aut.fault_margins(q, Plant.from_scenario(sc).observe(q))


@pytest.mark.parametrize("engine", VARIANTS)
@pytest.mark.parametrize(
    "outcome",
    [
        "converged",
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
def test_each_outcome_on_both_engines(outcome, engine):
    sc, strategy = scenario(outcome)
    r = run(sc, strategy, engine)
    assert r.outcome == outcome
    assert r.metrics["outcome"] == outcome and r.metrics["converged"] == (outcome == "converged")
    T = sc.frame_period
    assert 0 <= r.t_final <= sc.t_max + 1e-9
    if outcome in ("timeout", "local_minimum"):
        assert r.t_final == pytest.approx(sc.t_max)
    else:
        assert r.t_final < sc.t_max
    # The time it happened: the arc ends there.
    assert r.t[-1] == pytest.approx(r.t_final, abs=1e-9)
    if outcome in FAULT_INDEX:
        k = FAULT_INDEX[outcome]
        end = _margins(sc, r.q[-1])[k]
        if engine.startswith("continuous"):
            # located by solve_ivp's event: the margin is zero at t_final
            assert abs(end) < 1e-6, end
        else:
            # the first frame where the margin is negative; the frame before was fine
            before = _margins(sc, r.q[-2])[k]
            assert end < 0 <= before, (before, end)
    if outcome == "local_minimum":
        assert np.linalg.norm(r.twist[-1 if engine.startswith("continuous") else -2]) < 1e-4
        assert r.mode[-1] == "OFF_PREDICT" and r.metrics["final_error_px"] > 10
    if outcome == "zeno":
        jumps = [c.t for c in r.crossings]
        assert len(jumps) >= 2 and jumps[-1] - jumps[-2] <= sc.zeno_window
        assert r.t_final == pytest.approx(jumps[-1])
    if outcome == "vvs_failure":
        # the failure is at the switch to OFF_PREDICT, after the first frame
        assert r.t_final == pytest.approx(T, abs=1e-9)
        assert "OFF_PREDICT" not in set(r.mode)


def test_the_fault_starts_are_what_they_claim():
    """The singular start really goes singular, the turned target really is in front."""
    sc, _ = scenario("singularity")
    r = ebvs_hybrid.simulate(sc, strategy="hold", engine="sampled")
    J = sc.robot.jacobc(r.q[-1], sc.eMc)
    assert np.linalg.svd(J, compute_uv=False)[-1] < SIGMA_SINGULAR
    sc, _ = scenario("point_behind_camera")
    assert np.min(Plant.from_scenario(sc).observe(sc.q0).Z) > Z_MIN


@pytest.mark.parametrize("engine", VARIANTS)
def test_non_finite_start(engine):
    r = run(SC, "hold", engine, q0=np.full(7, np.nan))
    assert r.outcome == Outcome.NON_FINITE.value and r.t_final == 0.0


@pytest.mark.parametrize("engine", ENGINES)
def test_non_finite_command_mid_run(engine, monkeypatch):
    """Fault injection: from t = 0.5 s the controller's command is NaN. The run ends as
    non_finite_state within a frame of that time, without an exception (the continuous
    engine's solver meets NaN joint rates, then an SVD of NaNs)."""
    real = Automaton.command

    def command(self, d, t, obs):
        v, s = real(self, d, t, obs)
        return (np.full(6, np.nan) if t >= 0.5 else v), s

    monkeypatch.setattr(Automaton, "command", command)
    sc = SC.replace(t_max=2.0)
    # each engine's reference backend is the one that calls Automaton.command
    r = ebvs_hybrid.simulate(sc, strategy="ibvs", engine=engine, backend="reference")
    assert r.outcome == Outcome.NON_FINITE.value
    assert 0.5 - 1e-9 <= r.t_final <= 0.5 + 2 * sc.frame_period


@pytest.mark.parametrize("engine", ENGINES)
def test_vvs_error_becomes_the_outcome(engine, monkeypatch):
    """The engine's error-to-outcome path on its own: VVS raising at the switch into
    OFF_PREDICT (monkeypatched) ends the run as vvs_failure at that switch."""
    import ebvs_hybrid.hybrid.strategies.predict as predict

    def fail(*a, **k):
        raise VVSError("vvs: injected failure; allowed: nothing")

    monkeypatch.setattr(predict, "estimate_pose", fail)
    sc = load_scenario("paper-5.2")
    kw = {"backend": "reference"} if engine == "sampled" else {}  # the backend whose resets are the plug-in's
    r = ebvs_hybrid.simulate(sc, strategy="predict", engine=engine, **kw)
    assert r.outcome == Outcome.VVS_FAILURE.value
    ref = ebvs_hybrid.simulate(sc, strategy="hold", engine=engine, **kw)  # the same arc up to the first switch
    first_off = next(c.t for c in ref.crossings if c.event)
    assert r.t_final == pytest.approx(max(first_off, sc.frame_period), abs=1e-6)


def test_every_outcome_is_covered():
    covered = {
        "converged",
        "timeout",
        "joint_limit",
        "singularity",
        "feature_left_image",
        "point_behind_camera",
        "camera_retreat",
        "local_minimum",
        "vvs_failure",
        "zeno",
        "non_finite_state",
    }
    assert covered == {o.value for o in Outcome}
