"""A target of N ≥ 4 points (issue 20, item 6): the built-in ``six-points`` scenario converges
with ibvs, hold and predict on both engines and every backend alike; the interaction matrix
is 2N × 6 (finite differences of the projection); VVS recovers the pose from N = 5, 6, 8
points (OpenCV's ``solvePnP`` the oracle); three points or an odd count is one line from
``ebvs simulate`` (exit 2). The rule itself: tests/test_target_points.py."""

from __future__ import annotations

import subprocess
import sys
import tomllib

import cv2
import numpy as np
import pytest
from arcs import assert_same_arc
from scipy.spatial.transform import Rotation

import ebvs_hybrid
from ebvs_hybrid.cli.main import main
from ebvs_hybrid.engines.continuous.backends import why_not
from ebvs_hybrid.engines.continuous.driver import run_continuous
from ebvs_hybrid.hybrid.automaton import Automaton
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.scenario.definition import Scenario, load_scenario, scenario_to_toml
from ebvs_hybrid.servo.vvs import estimate_pose, estimate_poses

NAME = "six-points"
# (events, OFF intervals) of each strategy, as the scenario's description says
STORY = {"ibvs": (2, 0), "hold": (6, 3), "predict": (2, 1)}
ALLOWED = "allowed: an even number 2N of pixel coordinates, N ≥ 4"


@pytest.fixture(scope="module")
def six():
    return load_scenario(NAME)


def _events(r):
    return [(c.j, c.feature, c.region, c.direction, c.event) for c in r.crossings]


def test_the_target_is_six_points_not_a_square(six):
    assert six.s_star.shape == (2, 6) and six.P_o.shape == (3, 6)
    # the exact image at the goal: s* back-projected at Z*, seen from the camera at q*
    cMo = sm.inv(six.robot.fkine(six.q_star) @ six.eMc) @ six.wMo
    P_c = sm.transform_points(cMo, six.P_o)
    np.testing.assert_allclose(P_c[2], six.Z_star, atol=1e-12)
    np.testing.assert_allclose(six.camera.project(P_c), six.s_star, atol=1e-9)
    # no mirror symmetry about the centroid's vertical or horizontal line, no point symmetry
    c = six.s_star.mean(axis=1, keepdims=True)
    for flip in (np.diag([-1.0, 1.0]), np.diag([1.0, -1.0]), -np.eye(2)):
        image = flip @ (six.s_star - c) + c
        gap = max(np.abs(image[:, [i]] - six.s_star).max(axis=0).min() for i in range(6))
        assert gap > 35  # some reflected point is 35 px from every point: the sets differ
    # every square is clear of the others (Regions checks the band)
    d = np.abs(six.s_star[:, :, None] - six.s_star[:, None, :]).max(axis=0) + np.eye(6) * 1e9
    assert d.min() > six.regions.square


def test_export_round_trip(six, tmp_path):
    p = tmp_path / "six.toml"
    p.write_text(scenario_to_toml(six))
    back = load_scenario(p)
    assert back.to_dict() == six.to_dict()
    assert len(tomllib.loads(p.read_text())["target"]["desired_features_px"]) == 12


@pytest.mark.parametrize("strategy", list(STORY))
def test_sampled_engine_every_backend_alike(six, strategy):
    runs = {
        b: ebvs_hybrid.simulate(six, strategy=strategy, engine="sampled", backend=b)
        for b in ("compiled", "vm", "reference")
    }
    ref = runs["reference"]
    assert ref.outcome == "converged" and ref.features.shape[1:] == (2, 6)
    assert (ref.metrics["n_events"], ref.metrics["off_intervals"]) == STORY[strategy]
    for b, r in runs.items():
        assert r.outcome == ref.outcome, b
        assert np.array_equal(r.t, ref.t) and np.array_equal(r.j, ref.j) and np.array_equal(r.mode, ref.mode), b
        assert [(c.t, *e) for c, e in zip(r.crossings, _events(r))] == [
            (c.t, *e) for c, e in zip(ref.crossings, _events(ref))
        ], b
        np.testing.assert_allclose(r.q, ref.q, rtol=0, atol=1e-9, err_msg=b)


@pytest.mark.parametrize("strategy", list(STORY))
def test_continuous_engine_compiled_and_reference_alike(six, strategy):
    assert why_not(six, strategy) is None  # the compiled kernels cover N = 6
    ref = run_continuous(six, strategy, backend="reference")
    fast = run_continuous(six, strategy, backend="compiled")
    assert ref.outcome == "converged"
    assert (ref.metrics["n_events"], ref.metrics["off_intervals"]) == STORY[strategy]
    assert_same_arc(ref, fast, Automaton(six, strategy))


def test_five_points_an_odd_n_on_both_sampled_backends(six):
    """Five points (six-points without its first): an odd N, its own kernels."""
    five = six.replace(name="five-points", s_star=six.s_star[:, 1:])
    assert five.P_o.shape == (3, 5)
    for strategy, story in STORY.items():
        a = ebvs_hybrid.simulate(five, strategy=strategy, engine="sampled", backend="compiled")
        b = ebvs_hybrid.simulate(five, strategy=strategy, engine="sampled", backend="reference")
        assert a.outcome == b.outcome == "converged" and (a.metrics["n_events"], a.metrics["off_intervals"]) == story
        assert a.crossings == b.crossings and np.array_equal(a.t, b.t) and np.array_equal(a.mode, b.mode)


@pytest.mark.parametrize("interaction", ["desired", "mean"])
def test_the_other_interaction_matrices_on_both_sampled_backends(six, interaction):
    sc = six.replace(interaction=interaction)
    a = ebvs_hybrid.simulate(sc, strategy="predict", engine="sampled", backend="compiled")
    b = ebvs_hybrid.simulate(sc, strategy="predict", engine="sampled", backend="reference")
    assert a.outcome == b.outcome and _events(a) == _events(b) and np.array_equal(a.t, b.t)


def test_the_signals_and_specs_have_one_margin_per_point(six):
    from ebvs_hybrid.analysis.specs import check, signals
    from ebvs_hybrid.errors import ModelError
    from ebvs_hybrid.scenario.spec_grammar import builtin_specs, resolve_specs

    r = ebvs_hybrid.simulate(six, strategy="hold", engine="sampled")
    _, sig = signals(r, six)
    assert [k for k in sig if k.startswith("margin_")] == [f"margin_{i}" for i in range(1, 7)]
    np.testing.assert_array_equal(sig["margin"], np.min([sig[f"margin_{i}"] for i in range(1, 7)], axis=0))
    assert "margin_6 >= 0" in builtin_specs(six)[0].formula
    visible = check(r, six, resolve_specs(six, ["visible"]))[0]
    assert visible["satisfied"] and visible["robustness"] == pytest.approx(r.metrics["min_border_margin_px"])
    with pytest.raises(ModelError, match="margin_6"):  # the paper's four points have no sixth
        resolve_specs(load_scenario("paper-5.1"), ["always (margin_6 >= 0)"])


# ---------------------------------------------------------------- the interaction matrix
def _points(rng, n, depth=0.6):
    """``n`` camera-frame points of a tilted plane about ``depth`` m ahead, in view."""
    P = np.vstack([rng.uniform(-0.1, 0.1, (2, n)), np.zeros(n)])
    R = Rotation.from_rotvec(rng.uniform(-0.4, 0.4, 3)).as_matrix()
    return R @ P + np.array([[0.01], [-0.02], [depth]])


@pytest.mark.parametrize("n", [4, 5, 6, 8])
def test_interaction_matrix_is_2n_by_6_against_finite_differences(six, n):
    """``ṡ = L v``: the image of the points seen by a camera moving with twist ``v`` (camera
    frame; the new camera pose is ``exp(v t)``), central differences."""
    rng = np.random.default_rng(n)
    cam = six.camera
    P = _points(rng, n)
    for _ in range(3):
        v = rng.uniform(-1.0, 1.0, 6)
        h = 1e-6

        def s(t, v=v):
            return cam.project(sm.transform_points(sm.inv(sm.exp_twist(v, t)), P)).T.reshape(-1)

        L = cam.interaction_matrix(cam.project(P), P[2])
        assert L.shape == (2 * n, 6)
        fd = (s(h) - s(-h)) / (2 * h)
        np.testing.assert_allclose(L @ v, fd, rtol=0, atol=1e-5 * max(1.0, np.abs(fd).max()))


def test_the_law_uses_the_2n_by_6_matrix_at_the_goal(six):
    law = Automaton(six, "ibvs").law
    L_star, L_star_pinv = law.desired_interaction
    assert L_star.shape == (12, 6) and L_star_pinv.shape == (6, 12)
    np.testing.assert_allclose(L_star, six.camera.interaction_matrix(six.s_star, np.full(6, six.Z_star)))
    assert np.linalg.matrix_rank(L_star) == 6


# ---------------------------------------------------------------- VVS against OpenCV
@pytest.mark.parametrize("n", [5, 6, 8])
def test_vvs_recovers_a_known_pose_as_opencv_does(six, n):
    rng = np.random.default_rng(100 + n)
    cam = six.camera
    P_o = np.vstack([rng.uniform(-0.08, 0.08, (2, n)), np.zeros(n)])
    for _ in range(5):
        cMo = sm.se3(
            Rotation.from_rotvec(rng.uniform(-0.5, 0.5, 3)).as_matrix(),
            rng.uniform([-0.05] * 2 + [0.4], [0.05] * 2 + [0.9]),
        )
        uv = cam.project(sm.transform_points(cMo, P_o))
        est = estimate_pose(cam, P_o, uv)
        ok, rvec, tvec = cv2.solvePnP(P_o.T.copy(), uv.T.copy(), cam.K, np.zeros(5), flags=cv2.SOLVEPNP_ITERATIVE)
        assert ok
        cv = sm.se3(cv2.Rodrigues(rvec)[0], tvec.ravel())
        np.testing.assert_allclose(est.cMo, cMo, atol=1e-8)
        np.testing.assert_allclose(est.cMo, cv, atol=1e-6)
        assert est.residual < 1e-6
        # the batch (compiled step on columns) gives the same pose bit for bit
        poses, good = estimate_poses(cam, P_o, uv.reshape(-1, 1), est.cMo @ sm.transl(0.002, 0, 0))
        assert good[0]
        np.testing.assert_array_equal(poses[0], estimate_pose(cam, P_o, uv, est.cMo @ sm.transl(0.002, 0, 0)).cMo)


# ---------------------------------------------------------------- the one-line errors
@pytest.mark.parametrize(
    "features",
    [
        [249, 156, 382, 156, 388, 305],  # three points
        [249, 156, 382, 156, 388, 305, 247],  # an odd count
        [249, 156, 382, 156, 388, 305, 247, 304, 300],  # an odd count above 8
        [],
    ],
)
def test_three_points_or_an_odd_count_is_one_line(capsys, tmp_path, features):
    d = load_scenario("paper-5.1").to_dict()
    d["target"]["desired_features_px"] = features
    p = tmp_path / "bad.toml"
    import tomli_w

    p.write_text(tomli_w.dumps(d))
    assert main(["simulate", str(p)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and len(err.strip().splitlines()) == 1
    assert err.startswith("ebvs: error: target.desired_features_px: got ") and ALLOWED in err
    with pytest.raises(ebvs_hybrid.ModelError, match="^target.desired_features_px: "):
        Scenario.from_dict(d)


def test_the_error_from_the_command_line_has_no_traceback(tmp_path):
    d = load_scenario("paper-5.1").to_dict()
    d["target"]["desired_features_px"] = [249, 156, 382, 156, 388, 305]
    import tomli_w

    p = tmp_path / "three.toml"
    p.write_text(tomli_w.dumps(d))
    done = subprocess.run(
        [sys.executable, "-m", "ebvs_hybrid.cli.main", "simulate", str(p)], capture_output=True, text=True
    )
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.strip().splitlines() == [
        "ebvs: error: target.desired_features_px: got [249, 156, 382, 156, 388, 305]; " + ALLOWED
    ]


def test_replace_with_three_points_is_refused(six):
    with pytest.raises(ebvs_hybrid.ModelError, match="^target.desired_features_px: .*N ≥ 4$"):
        six.replace(s_star=six.s_star[:, :3])
