"""Specifications: the signals, the rtamt robustness on both engines, the jump convention,
[[spec]] tables, ``ebvs check`` and the sweep's robustness columns."""

import json
import math
import tomllib

import numpy as np
import pytest

import ebvs_hybrid
from ebvs_hybrid.analysis.specs import check, dense_times, signals
from ebvs_hybrid.cli import main as cli
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.hybrid.automaton import Z_MIN
from ebvs_hybrid.hybrid.metrics import off_spans
from ebvs_hybrid.scenario.definition import Scenario, load_scenario, scenario_to_toml
from ebvs_hybrid.scenario.spec_grammar import OFF_BOUND_S, Spec, builtin_specs, resolve_specs
from ebvs_hybrid.servo.plant import Plant


@pytest.fixture(scope="module")
def sc():
    return load_scenario("paper-5.1")


@pytest.fixture(scope="module")
def runs(sc):
    return {eng: ebvs_hybrid.simulate(sc, strategy="hold", engine=eng) for eng in ("sampled", "continuous")}


def _by_name(rows):
    return {r["name"]: r for r in rows}


@pytest.mark.parametrize("engine", ["sampled", "continuous"])
def test_builtin_robustness_is_the_closed_form(sc, runs, engine):
    """visible = min margin, converges = tol - min error, off_bounded = 1 s - longest span,
    in_front = min depth - Z_MIN, each computed here from the arc without rtamt."""
    r = runs[engine]
    rho = {k: v["robustness"] for k, v in _by_name(check(r, sc)).items()}
    assert rho["visible"] == r.metrics["min_border_margin_px"]
    err = np.max(np.abs(r.features - sc.s_star), axis=(1, 2))
    assert rho["converges"] == pytest.approx(sc.tolerance_px - err.min(), abs=1e-12)
    spans = off_spans(r.t, r.mode)
    if engine == "continuous":  # the span ends at the jump back to ON: its pre-jump sample
        longest = max(t1 - t0 for t0, t1, _ in spans)
    else:  # the last OFF frame
        longest = max(r.t[(r.t <= t1) & (r.mode != "ON")].max() - t0 for t0, t1, _ in spans)
    assert rho["off_bounded"] == pytest.approx(OFF_BOUND_S - longest, abs=1e-12)
    plant = Plant.from_scenario(sc)
    zmin = min(plant.observe(q, t).P_c[2].min() for q, t in zip(r.q, r.t))
    assert rho["in_front"] == pytest.approx(zmin - Z_MIN, abs=1e-12)
    assert all(v["satisfied"] == (v["robustness"] >= 0) for v in check(r, sc))


def test_the_continuous_arc_has_jumps_and_the_dense_monitor_sees_both_sides(sc, runs):
    r = runs["continuous"]
    assert np.any(np.diff(r.t) == 0)  # the HyEQ convention: two samples at a jump
    t = dense_times(r.t)
    assert np.all(np.diff(t) > 0) and np.max(np.abs(t - r.t)) < 1e-14
    # The pre-jump side: OFF at the instant of the jump back to ON is seen...
    t0, t1, _ = max(off_spans(r.t, r.mode), key=lambda s: s[1] - s[0])
    exact = Spec("x", f"always (off_time <= {t1 - t0!r})")
    assert check(r, sc, [exact])[0]["robustness"] == pytest.approx(0.0, abs=1e-12)
    # ...and the post-jump side: the ON sample after the first ON->OFF jump is the OFF one's twin.
    off_any = Spec("y", "always (off <= 0.5)")
    assert check(r, sc, [off_any])[0]["robustness"] == -0.5


def test_signals_are_finite_and_named(sc, runs):
    t, sig = signals(runs["sampled"], sc)
    assert len(t) == len(runs["sampled"].t)
    assert set(sig) >= {"margin_1", "margin", "error", "mode", "off", "off_time", "depth", "sigma_min", "joint_margin"}
    assert np.all(sig["sigma_min"] > 0) and np.all(sig["joint_margin"] > 0)
    assert np.array_equal(sig["off"] == 1, runs["sampled"].mode != "ON")


def test_the_sampled_engine_is_discrete_time(sc, runs):
    """A bound in discrete time must be a multiple of T; a formula over the frames."""
    r = runs["sampled"]
    assert check(r, sc, [Spec("z", "eventually[0,0.08] (error <= 1000)")])[0]["robustness"] > 0
    with pytest.raises(ModelError, match="--spec"):
        resolve_specs(sc, ["eventually[0,0.05] (error <= 1)"])


def test_scenario_spec_tables_round_trip_and_are_checked(sc, runs, tmp_path):
    d = sc.to_dict()
    d["spec"] = [{"name": "near", "formula": "always (margin >= 10)"}]
    sc2 = Scenario.from_dict(d)
    back = Scenario.from_dict(tomllib.loads(scenario_to_toml(sc2)))
    assert back.specs == (("near", "always (margin >= 10)"),) == sc2.specs
    rows = _by_name(check(runs["sampled"], sc2))
    assert list(rows) == ["visible", "converges", "off_bounded", "in_front", "near"]
    assert rows["near"]["robustness"] == pytest.approx(rows["visible"]["robustness"] - 10)


@pytest.mark.parametrize(
    "entry, field",
    [
        ({"name": "x", "formula": "always (zz >= 0)"}, "spec[0].formula"),
        ({"name": "x", "formula": "always ("}, "spec[0].formula"),
        ({"name": "visible", "formula": "always (margin >= 0)"}, "spec[0].name"),
        ({"name": "x"}, "spec[0].formula"),
        ({"name": "x", "formula": "margin > 0", "unit": "px"}, "spec[0].unit"),
    ],
)
def test_bad_spec_tables_are_one_line_errors(sc, entry, field):
    d = sc.to_dict()
    d["spec"] = [entry]
    with pytest.raises(ModelError) as e:
        Scenario.from_dict(d)
    assert str(e.value).startswith(field + ":") and "\n" not in str(e.value)


def test_cli_check_json_and_errors(tmp_path, capsys):
    d = load_scenario("paper-5.1").to_dict()
    d["spec"] = [{"name": "near", "formula": "always (margin >= 10)"}]
    f = tmp_path / "s.toml"
    f.write_text(scenario_to_toml(Scenario.from_dict(d)))
    assert cli.main(["check", str(f), "--engine", "sampled", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["name"] for r in rows] == ["visible", "converges", "off_bounded", "in_front", "near"]
    assert all(set(r) == {"name", "formula", "robustness", "satisfied"} for r in rows)
    assert (
        cli.main(["check", str(f), "--engine", "sampled", "--spec", "near", "--spec", "always (error < 1e9)", "--json"])
        == 0
    )
    assert [r["name"] for r in json.loads(capsys.readouterr().out)] == ["near", "always (error < 1e9)"]
    for bad in ("always (zz > 0)", "nope", "always ("):
        assert cli.main(["check", "paper-5.1", "--spec", bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("ebvs: error: --spec: got")


def test_sweep_rows_carry_the_builtin_robustness(sc):
    from ebvs_hybrid.analysis.sweep import COLUMNS, run_batch_rows, run_one

    q0s = [
        sc.q0.tolist(),
        (sc.q0 + np.radians([0, 95, 0, 0, 0, 0, 0])).tolist(),
    ]  # the nominal start, one beyond joint 2's limit
    rows = run_batch_rows("paper-5.1", [0, 1], q0s, "hold", specs=True)
    assert [c for c in COLUMNS if c.startswith("robustness_")] == [f"robustness_{s.name}" for s in builtin_specs(sc)]
    ref = _by_name(check(ebvs_hybrid.simulate(sc, strategy="hold", engine="sampled"), sc))
    for name, v in ref.items():
        assert rows[0][f"robustness_{name}"] == v["robustness"]
        assert math.isnan(rows[1][f"robustness_{name}"])
    assert run_one("paper-5.1", 0, q0s[0], "hold", specs=True) == rows[0]
    # Without specs the columns are empty (the batch stays a batch: no replay).
    plain = run_batch_rows("paper-5.1", [0], q0s[:1], "hold")[0]
    assert all(math.isnan(plain[f"robustness_{name}"]) for name in ref)
    assert {k: v for k, v in plain.items() if not k.startswith("robustness_")} == {
        k: v for k, v in rows[0].items() if not k.startswith("robustness_")
    }


def test_a_parsed_monitor_is_reused_with_the_fresh_monitors_result(sc, runs):
    """spec_grammar._parsed keeps one parsed rtamt monitor per formula and period, and evaluate_formula
    hands it the signals the formula names: on every run of both engines that gives what a
    monitor parsed for that run, given every signal, gives."""
    from ebvs_hybrid.analysis import specs
    from ebvs_hybrid.scenario import spec_grammar

    for r in runs.values():
        period = specs._period(r)
        t, sig = signals(r, sc)
        t = t if period is not None else dense_times(t)
        for s in builtin_specs(sc):
            fresh = spec_grammar._monitor(s.formula, period)
            if period is None:
                out = fresh.evaluate(*[[n, np.column_stack([t, sig[n]]).tolist()] for n in spec_grammar.SIGNALS])
            else:
                out = fresh.evaluate({"time": t.tolist(), **{n: sig[n].tolist() for n in spec_grammar.SIGNALS}})
            assert spec_grammar.evaluate_formula(s.formula, t, sig, period) == float(out[0][1])


def test_the_geometric_signals_are_the_per_sample_functions(sc, runs):
    """signals' depth, σ_min and joint margin (all samples at once) are Plant.observe's,
    robot.jacobc's and robot.limit_margin's at each sample."""
    from ebvs_hybrid.servo.plant import Plant

    plant = Plant.from_scenario(sc)
    for r in runs.values():
        t, sig = signals(r, sc)
        for k in range(0, len(t), 7):
            q = r.q[k]
            assert sig["depth"][k] == pytest.approx(float(np.min(plant.observe(q, t[k]).P_c[2])), abs=1e-14)
            assert sig["sigma_min"][k] == pytest.approx(
                float(np.linalg.svd(sc.robot.jacobc(q, sc.eMc), compute_uv=False)[-1]), abs=1e-14
            )
            assert sig["joint_margin"][k] == sc.robot.limit_margin(q)
