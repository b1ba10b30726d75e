"""ebvs_hybrid.scenario.spec_grammar: the STL grammar of the specs, checked without a run
(the signals of a run and its robustness: tests/test_specs.py)."""

import subprocess
import sys

import numpy as np
import pytest

from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.scenario.definition import load_scenario
from ebvs_hybrid.scenario.spec_grammar import (
    BUILTIN_NAMES,
    ROBUSTNESS_COLUMNS,
    SIGNALS,
    builtin_specs,
    check_scenario_specs,
    evaluate_formula,
    resolve_specs,
    validate_formula,
)


def test_the_builtins_read_the_scenario():
    sc = load_scenario("paper-5.1")
    specs = builtin_specs(sc)
    assert tuple(s.name for s in specs) == BUILTIN_NAMES
    assert tuple(f"robustness_{n}" for n in BUILTIN_NAMES) == ROBUSTNESS_COLUMNS
    assert specs[1].formula == f"eventually[0,{sc.t_max!r}] (error <= {sc.tolerance_px!r})"
    assert [s.name for s in resolve_specs(sc)] == list(BUILTIN_NAMES)
    assert resolve_specs(sc, ["always (t >= 0)"])[0].formula == "always (t >= 0)"


@pytest.mark.parametrize("period", [None, 0.5])
def test_robustness_of_always_and_eventually_is_the_closed_form(period):
    t = np.arange(4) * 0.5
    sig = {name: np.array([3.0, 1.0, 2.0, 5.0]) for name in SIGNALS}
    assert evaluate_formula("always (margin >= 0.5)", t, sig, period) == pytest.approx(1.0 - 0.5)
    assert evaluate_formula("eventually[0,1] (error <= 4)", t, sig, period) == pytest.approx(4 - 1.0)


@pytest.mark.parametrize(
    "entries, field",
    [
        ([{"name": "x", "formula": "always (zz >= 0)"}], "spec[0].formula"),
        ([{"name": "in_front", "formula": "always (depth >= 0)"}], "spec[0].name"),
        ([("a", "always (t >= 0)"), ("a", "always (t >= 1)")], "spec[1].name"),
        ("always (t >= 0)", "spec"),
        ([3], "spec[0]"),
    ],
)
def test_bad_entries_are_one_line_errors(entries, field):
    with pytest.raises(ModelError) as e:
        check_scenario_specs(entries, 0.04)
    assert str(e.value).startswith(field + ":") and "\n" not in str(e.value)


def test_a_formula_without_finite_robustness_or_text_is_refused():
    for bad in ("", "   ", None, "always (t >= 0) and"):
        with pytest.raises(ModelError, match="^--spec: got"):
            validate_formula(bad, "--spec")
    assert validate_formula("always (t >= 0)", "--spec") == "always (t >= 0)"


def test_a_scenario_is_checked_without_the_analysis_layer():
    """Loading a scenario with [[spec]] tables imports nothing of ebvs_hybrid.analysis (the
    grammar is in the scenario layer; no import runs up)."""
    code = (
        "import sys\n"
        "from ebvs_hybrid.scenario.definition import Scenario, load_scenario\n"
        "d = load_scenario('paper-5.1').to_dict(); d['spec'] = [{'name': 'near', 'formula': 'always (margin >= 1)'}]\n"
        "assert Scenario.from_dict(d).specs == (('near', 'always (margin >= 1)'),)\n"
        "print(sorted(m for m in sys.modules if m.startswith('ebvs_hybrid.analysis')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
