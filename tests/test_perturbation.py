"""ebvs_hybrid.scenario.perturbation: the draws, the reasons a start is invalid, the redraws."""

import re

import numpy as np
import pytest

from ebvs_hybrid import load_scenario
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.scenario import perturbation
from ebvs_hybrid.scenario.perturbation import ATTEMPTS, draw_perturbations, draw_valid_perturbations, invalid_reason

REASONS = {
    "joint": r"joint \d at -?[\d.]+° beyond \[-\d+, \d+\]°",
    "point": r"point \d behind the camera \(depth -?[\d.]+ m, at least 0\.01 m needed\)",
    "feature": r"feature \d outside the image \(u = -?[\d.]+, v = -?[\d.]+ px; the image is 640 × 480 px\)",
}


def _accepted(sc, q) -> bool:
    try:
        sc.replace(q0=q)
    except ModelError:
        return False
    return True


@pytest.mark.parametrize("name", ["paper-5.1", "paper-5.2"])
def test_the_reason_is_none_exactly_when_the_scenario_accepts_the_start(name):
    """Oracle: the scenario's own validation (Scenario.replace), on draws near and far."""
    sc = load_scenario(name)
    kinds = set()
    for scale in (1.0, 6.0):
        for dq in draw_perturbations(sc, 150, 7, scale):
            q = sc.q0 + np.radians(dq)
            why = invalid_reason(sc, q)
            assert (why is None) == _accepted(sc, q), (scale, dq, why)
            if why is not None:
                kind = why.split(" ")[0]
                assert re.fullmatch(REASONS[kind], why), why
                kinds.add(kind)
    assert "feature" in kinds and ("point" in kinds or name == "paper-5.1")


def test_a_joint_beyond_its_limit_is_named_with_its_angle():
    sc = load_scenario("paper-5.1")
    q = sc.q0.copy()
    q[1] = np.radians(97.3)
    assert invalid_reason(sc, q) == "joint 2 at 97.3° beyond [-91, 91]°"
    assert invalid_reason(sc, np.full(7, np.nan)) == "not 7 finite joint angles"


@pytest.mark.parametrize("name", ["paper-5.1", "paper-5.2"])
def test_redrawn_starts_are_valid_and_few_stay_invalid(name):
    """The issue's bar: at most a few per cent invalid in the paper scenarios' own sweeps
    (a third of the first draws leave the image)."""
    sc = load_scenario(name)
    first = draw_perturbations(sc, 200, 0)
    d = draw_valid_perturbations(sc, 200, 0)
    first_bad = np.array([invalid_reason(sc, sc.q0 + np.radians(x)) is not None for x in first])
    assert first_bad.mean() > 0.25  # what the redraw is for
    assert d.invalid.mean() <= 0.03
    for i in range(200):
        valid_now = invalid_reason(sc, sc.q0 + np.radians(d.dq[i])) is None
        assert valid_now != d.invalid[i]
        if not first_bad[i]:  # a valid first draw is kept as drawn
            assert d.attempts[i] == 1 and np.array_equal(d.dq[i], first[i])
        else:
            assert d.attempts[i] > 1 and not np.array_equal(d.dq[i], first[i])
    assert d.redraws == int(d.attempts.sum()) - 200 >= int(first_bad.sum())


def test_run_i_depends_only_on_seed_and_i():
    sc = load_scenario("paper-5.2")
    small, big = draw_valid_perturbations(sc, 6, 3), draw_valid_perturbations(sc, 40, 3)
    np.testing.assert_array_equal(small.dq, big.dq[:6])
    np.testing.assert_array_equal(small.attempts, big.attempts[:6])
    assert not np.array_equal(draw_valid_perturbations(sc, 6, 4).dq, small.dq)
    # by name (cached, read-only) and by object: the same draws
    named = draw_valid_perturbations("paper-5.2", 6, 3)
    np.testing.assert_array_equal(named.dq, small.dq)
    assert not named.dq.flags.writeable


def test_a_run_with_no_valid_draw_keeps_its_first_and_is_marked():
    sc = load_scenario("paper-5.1")
    d = draw_valid_perturbations(sc, 3, 0, scale=400.0, attempts=5)
    assert d.invalid.all() and (d.attempts == 5).all()
    np.testing.assert_array_equal(d.dq, draw_perturbations(sc, 3, 0, 400.0))
    assert ATTEMPTS >= 10
    with pytest.raises(ModelError):
        draw_valid_perturbations(sc, 3, 0, attempts=0)


# ------------------------------------------------------------------ the drawing, vectorised
def run_by_run(sc, n, seed, scale=1.0, attempts=ATTEMPTS):
    """The oracle: the drawing as it was written before it was vectorised, run by run with
    numpy's own SeedSequence children and :func:`invalid_reason` on every draw."""
    dim, sigma = sc.q0.shape[0], scale * float(sc.joint_sigma_deg)
    kids = np.random.SeedSequence(seed).spawn(n)
    dq = np.array([np.random.default_rng(c).normal(0.0, 1.0, dim) for c in kids]) * sigma
    tries, bad = np.ones(n, dtype=int), np.zeros(n, dtype=bool)
    for i in range(n):
        if invalid_reason(sc, sc.q0 + np.radians(dq[i])) is None:
            continue
        for a in range(1, attempts):
            tries[i] += 1
            d = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i, a))).normal(0.0, 1.0, dim)
            if invalid_reason(sc, sc.q0 + np.radians(d * sigma)) is None:
                dq[i] = d * sigma
                break
        else:
            bad[i] = True
    return dq, tries, bad


@pytest.mark.parametrize("name", ["paper-5.1", "paper-5.2"])
@pytest.mark.parametrize(
    "seed, n, scale, attempts, chunk",
    [(0, 300, 1.0, ATTEMPTS, None), (2**40 + 3, 200, 3.0, 3, None), (11, 150, 8.0, ATTEMPTS, 7)],
)
def test_the_starts_are_those_of_the_run_by_run_drawing(name, seed, n, scale, attempts, chunk, monkeypatch):
    """Every start, count of draws and invalid mark equal the oracle's, bit for bit (also
    when the validity is computed in chunks of a few rows)."""
    if chunk:
        monkeypatch.setattr(perturbation, "_CHUNK", chunk)
    sc = load_scenario(name)
    d = draw_valid_perturbations(sc, n, seed, scale, attempts)
    dq, tries, bad = run_by_run(sc, n, seed, scale, attempts)
    assert d.redraws > n // 4 and (bad.any() or attempts == ATTEMPTS)  # the redraws are exercised
    np.testing.assert_array_equal(d.dq, dq)
    np.testing.assert_array_equal(d.attempts, tries)
    np.testing.assert_array_equal(d.invalid, bad)


def test_a_prefix_of_the_runs_is_drawn_alike_for_any_n():
    sc = load_scenario("paper-5.2")
    draws = [draw_valid_perturbations(sc, n, 5, 3.0, 4) for n in (1, 17, 400)]
    assert draws[-1].invalid.any() and draws[-1].redraws > 0
    for d in draws[:-1]:
        for got, full in zip(d, draws[-1]):
            np.testing.assert_array_equal(got, full[: len(got)])


@pytest.mark.parametrize("name, scale", [("paper-5.1", 1.0), ("paper-5.2", 6.0)])
def test_accepted_is_invalid_reason_on_both_sides_of_the_boundary(name, scale):
    """Starts bisected to within rounding of where the scenario starts rejecting them (a
    feature on the image border: on the way from q0 to a rejected draw the features leave
    the image before a point comes within 1 cm): the vectorised check gives
    invalid_reason's answer there too, where the stacked products round differently."""
    sc = load_scenario(name)
    far = [sc.q0 + np.radians(x) for x in draw_perturbations(sc, 60, 2, scale)]
    far = [q for q in far if invalid_reason(sc, q) is not None and not invalid_reason(sc, q).startswith("joint")]
    near, kinds = [], set()
    for q in far[:12]:
        lo, hi = 0.0, 1.0  # sc.q0 + lo·(q - sc.q0) valid, + hi·(...) not
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if invalid_reason(sc, sc.q0 + mid * (q - sc.q0)) is None else (lo, mid)
        kinds.add(invalid_reason(sc, sc.q0 + hi * (q - sc.q0)).split(" ")[0])
        near += [sc.q0 + t * (q - sc.q0) for t in (lo, hi, np.nextafter(hi, 2), lo - 1e-12, hi + 1e-12)]
    near = np.array(near)
    expected = [invalid_reason(sc, q) is None for q in near]
    assert 0 < sum(expected) < len(expected) and kinds == {"feature"}
    assert perturbation._accepted(sc, near).tolist() == expected


def test_normals_of_two_word_spawn_keys_are_numpys():
    keys = np.array([[0, 1], [5, 19], [2**32 - 1, 3]])
    for seed in (0, 2**64 + 11):
        want = [
            np.random.default_rng(np.random.SeedSequence(seed, spawn_key=tuple(k))).normal(0.0, 1.0, 7)
            for k in keys.tolist()
        ]
        np.testing.assert_array_equal(perturbation._normals(seed, keys, 7), np.array(want))
