"""Falsification: differential evolution beats random sampling at the same budget, the
worst start reproduces, the batch shortcut is the single-run robustness."""

import json

import numpy as np
import pytest

import ebvs_hybrid
from ebvs_hybrid.analysis.falsify import PENALTY, batch_robustness, falsify, random_search
from ebvs_hybrid.analysis.specs import check
from ebvs_hybrid.cli import main as cli
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.scenario.definition import load_scenario
from ebvs_hybrid.scenario.spec_grammar import builtin_specs

BUDGET, SEED = 60, 1


@pytest.mark.parametrize("method", ["cma", "de"])
def test_the_optimisers_find_a_less_robust_start_than_random_sampling(method):
    """paper-5.1 with hold, spec visible, the same budget and seed: CMA-ES and DE find a
    start whose run takes a feature out of the image (ρ < 0); the random draws do not."""
    ideal = load_scenario("paper-5.1").replace(limits=False)  # under the speed limits hold keeps every feature
    best = falsify(ideal, "hold", "visible", BUDGET, SEED, method=method)
    rnd = random_search(ideal, "hold", "visible", BUDGET, SEED)
    assert best.evaluations == rnd.evaluations == BUDGET
    assert best.robustness < 0 < rnd.robustness
    assert best.history[-1] == best.robustness and np.all(np.diff(best.history) <= 0)


def test_the_worst_start_file_reproduces_the_robustness(tmp_path, capsys):
    out = tmp_path / "worst.toml"
    argv = [
        "falsify",
        "paper-5.1",
        "--strategy",
        "hold",
        "--spec",
        "visible",
        "--budget",
        "20",
        "--seed",
        "3",
        "--out",
        str(out),
        "--json",
    ]
    assert cli.main(argv) == 0
    found = json.loads(capsys.readouterr().out)
    assert {"robustness", "q0_deg", "evaluations"} <= set(found) and found["evaluations"] == 20
    # The file records the engine it was found on: check and simulate with their default
    # options run it there (the continuous engine's arc gives another robustness).
    assert cli.main(["check", str(out), "--spec", "visible", "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert row["robustness"] == found["robustness"]
    assert cli.main(["simulate", str(out), "--json"]) == 0
    m = json.loads(capsys.readouterr().out)
    assert m["engine"] == "sampled" and m["min_border_margin_px"] == found["robustness"]
    sc = load_scenario(out)
    assert sc.strategy == "hold" and sc.engine == "sampled" and np.degrees(sc.q0).tolist() == found["q0_deg"]
    assert load_scenario("paper-5.1").engine == "continuous"  # a file without one: the arc of record


def test_the_batch_shortcut_is_the_rtamt_robustness():
    sc = load_scenario("paper-5.1")
    q0s = sc.q0 + np.radians(np.random.default_rng(5).uniform(-4, 4, (10, 7)))
    b = ebvs_hybrid.simulate_batch(sc, q0=q0s, strategy="hold")
    specs = {s.name: s for s in builtin_specs(sc)}
    seen = 0
    for i in range(len(q0s)):
        if not b.valid[i]:
            assert batch_robustness(specs["visible"], sc, b, i) == PENALTY
            continue
        ref = {c["name"]: c["robustness"] for c in check(ebvs_hybrid.simulate(sc, "hold", "sampled", q0=q0s[i]), sc)}
        for name in ("visible", "converges", "in_front"):
            rho = batch_robustness(specs[name], sc, b, i)
            if rho is not None:
                assert rho == ref[name]
                seen += 1
    assert seen >= 5 and batch_robustness(specs["in_front"], sc, b, int(np.argmax(b.valid))) is None


def test_a_formula_spec_and_the_uncertainty_box_run_on_single_runs():
    f = falsify("paper-5.1", "predict", "always (error <= 200)", 10, 0, uncertainty=True)
    sc = f.scenario
    assert abs(sc.uncertainty.focal_error) <= 0.05 and abs(sc.uncertainty.depth_error) <= 0.2
    again = check(ebvs_hybrid.simulate(sc, "predict", "sampled"), sc, [f.spec])[0]["robustness"]
    assert again == f.robustness


@pytest.mark.parametrize(
    "argv, field",
    [
        (["--budget", "0"], "--budget"),
        (["--budget", "5", "--out", "x.txt"], "--out"),
        (["--budget", "5", "--spec", "bogus"], "--spec"),
        (["--budget", "5", "--box-sigmas", "-1"], "--box-sigmas"),
    ],
)
def test_falsify_bad_arguments_are_one_line_errors(tmp_path, capsys, argv, field):
    base = ["falsify", "paper-5.1", "--spec", "visible", "--out", str(tmp_path / "w.toml")]
    assert cli.main(base + argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"ebvs: error: {field}: got")
    assert not (tmp_path / "w.toml").exists()


def test_a_box_of_refused_starts_is_an_error():
    with pytest.raises(ModelError, match="budget"):
        falsify("paper-5.1", "hold", "visible", 5, 0, box_sigmas=1000.0)
