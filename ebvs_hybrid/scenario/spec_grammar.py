"""The grammar of a specification: the STL formulas (rtamt syntax) over the signals of a run,
the built-in specifications and a scenario's ``[[spec]]`` tables, checked when the scenario is
made (:func:`check_scenario_specs`), and rtamt's evaluation of a formula on signal arrays.

The signals (:func:`signal_names`; their values on a run: :mod:`ebvs_hybrid.analysis.specs`):
``margin_1..N`` (one per target point; :data:`SIGNALS` for the seed's four), ``margin`` (px),
``error`` (px), ``mode`` (0 ON, 1 OFF_HOLD, 2 OFF_PREDICT, 3
OFF_ODOMETRY), ``off``, ``off_time`` (s), ``depth`` (m), ``sigma_min``, ``joint_margin`` (rad)
and ``t`` (s).

The built-in specifications (:func:`builtin_specs`, ``T_max`` and ``tol`` from the scenario)::

    visible      always (margin_1 >= 0 and margin_2 >= 0 and ... and margin_N >= 0)
    converges    eventually[0, T_max] (error <= tol)
    off_bounded  always (off_time <= 1.0)            every OFF span ends within 1 s
    in_front     always (depth >= Z_MIN)             Z_MIN = 0.01 m (automaton.Z_MIN)

A formula is accepted when rtamt parses it and gives it a finite robustness on a short trace,
in dense and in discrete time (:func:`validate_formula`).

Example
-------
>>> check_scenario_specs([{"name": "near", "formula": "always (error <= 50)"}], 0.04)
(('near', 'always (error <= 50)'),)
>>> [s.name for s in builtin_specs(type("Sc", (), {"t_max": 10.0, "tolerance_px": 1.0}))]
['visible', 'converges', 'off_bounded', 'in_front']
"""

from __future__ import annotations

import functools
import logging
import math
import re
from dataclasses import dataclass

import numpy as np

from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.hybrid.automaton import Z_MIN

__all__ = [
    "SIGNALS",
    "signal_names",
    "scenario_signals",
    "n_points",
    "allowed",
    "Spec",
    "builtin_specs",
    "scenario_specs",
    "BUILTIN_NAMES",
    "OFF_BOUND_S",
    "resolve_specs",
    "validate_formula",
    "check_scenario_specs",
    "evaluate_formula",
    "rtamt_message",
    "ALLOWED",
    "ROBUSTNESS_COLUMNS",
]

OFF_BOUND_S = 1.0  # s: off_bounded's bound on an OFF span
N_FEATURES = 4  # the seed's target (a scenario's own: scenario_signals)
_COMMON = ("margin", "error", "mode", "off", "off_time", "depth", "sigma_min", "joint_margin", "t")


@functools.cache
def signal_names(n_points: int = N_FEATURES) -> tuple:
    """The signals of a run on a target of ``n_points`` points: ``margin_1..N``, then the
    rest (the module docstring).

    >>> signal_names(5)[:6]
    ('margin_1', 'margin_2', 'margin_3', 'margin_4', 'margin_5', 'margin')
    """
    return (*(f"margin_{i + 1}" for i in range(n_points)), *_COMMON)


def n_points(sc) -> int:
    """The number of target points of scenario ``sc`` (the seed's four for an object
    without ``s_star``)."""
    s = getattr(sc, "s_star", None)
    return N_FEATURES if s is None else int(np.shape(s)[1])


def scenario_signals(sc) -> tuple:
    """:func:`signal_names` of scenario ``sc``'s target."""
    return signal_names(n_points(sc))


SIGNALS = signal_names(N_FEATURES)
BUILTIN_NAMES = ("visible", "converges", "off_bounded", "in_front")
ROBUSTNESS_COLUMNS = tuple(f"robustness_{n}" for n in BUILTIN_NAMES)
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,63}$")


def allowed(names: tuple = SIGNALS) -> str:
    """What a formula may be (the message of a bad one), over the signals ``names``."""
    return "an STL formula (rtamt syntax) over the signals " + ", ".join(names)


ALLOWED = allowed(SIGNALS)


@dataclass(frozen=True)
class Spec:
    """A named STL formula over :data:`SIGNALS`."""

    name: str
    formula: str


def builtin_specs(sc) -> tuple[Spec, ...]:
    """``visible``, ``converges``, ``off_bounded``, ``in_front`` for scenario ``sc`` (the
    formulas of the module docstring, with ``sc.t_max`` and ``sc.tolerance_px``)."""
    visible = " and ".join(f"margin_{i + 1} >= 0" for i in range(n_points(sc)))
    return (
        Spec("visible", f"always ({visible})"),
        Spec("converges", f"eventually[0,{_num(sc.t_max)}] (error <= {_num(sc.tolerance_px)})"),
        Spec("off_bounded", f"always (off_time <= {_num(OFF_BOUND_S)})"),
        Spec("in_front", f"always (depth >= {_num(Z_MIN)})"),
    )


def _num(x: float) -> str:
    """A float as rtamt reads it back exactly (``repr``; no exponent)."""
    text = repr(float(x))
    return text if "e" not in text else np.format_float_positional(float(x), unique=True, trim="-")


def scenario_specs(sc) -> tuple[Spec, ...]:
    """The built-ins followed by the scenario's own ``[[spec]]`` tables."""
    return builtin_specs(sc) + tuple(Spec(n, f) for n, f in getattr(sc, "specs", ()))


def resolve_specs(sc, wanted=None, field: str = "--spec") -> list[Spec]:
    """The specs to check: all of :func:`scenario_specs` when ``wanted`` is empty, else each
    entry of ``wanted`` as a spec name or, when it is no name, as a formula (validated; a
    bad one raises :class:`ModelError` naming ``field``)."""
    known = {s.name: s for s in scenario_specs(sc)}
    if not wanted:
        return list(known.values())
    out, names = [], scenario_signals(sc)
    for text in wanted:
        if text in known:
            out.append(known[text])
        elif _NAME.match(str(text)) and str(text) not in names:
            raise ModelError(field, text, "a spec name (" + ", ".join(known) + ") or " + allowed(names))
        else:
            out.append(Spec(str(text), validate_formula(text, field, sc.frame_period, names)))
    return out


# ------------------------------------------------------------------------- rtamt
def _monitor(formula: str, period: float | None, names: tuple = SIGNALS):
    """A parsed rtamt monitor over the signals ``names``: dense time (``period`` None) or
    discrete time with sampling period ``period`` s. rtamt's own messages on an undeclared name go to the root logger;
    they are silenced (every signal is declared, an unknown name is an error)."""
    import rtamt

    spec = rtamt.StlDenseTimeSpecification() if period is None else rtamt.StlDiscreteTimeSpecification()
    for name in names:
        spec.declare_var(name, "float")
    if period is not None:
        spec.set_sampling_period(period, "s", 0.1)
    spec.spec = formula
    previous = logging.root.manager.disable
    logging.disable(logging.CRITICAL)
    try:
        spec.parse()
    finally:
        logging.disable(previous)
    return spec


@functools.lru_cache(maxsize=64)
def _parsed(formula: str, period: float | None, names: tuple = SIGNALS):
    """:func:`_monitor`, parsed once per formula and period: rtamt's offline evaluation of a
    parsed specification keeps no state from one trace to the next (``tests/test_specs.py``
    checks a reused monitor against fresh ones), and parsing costs more than evaluating."""
    return _monitor(formula, period, names)


@functools.lru_cache(maxsize=256)
def _used(formula: str, names: tuple = SIGNALS) -> tuple:
    """The signals of ``names`` that ``formula`` names (the only ones handed to rtamt: it
    evaluates every signal it is given, and the others cannot change the robustness)."""
    return tuple(n for n in names if re.search(rf"(?<![A-Za-z0-9_]){n}(?![A-Za-z0-9_])", formula)) or names[:1]


def evaluate_formula(formula: str, t: np.ndarray, sig: dict, period: float | None) -> float:
    """rtamt's robustness of ``formula`` at ``t[0]`` on the signals ``sig`` (name: array over
    ``t``; every one declared): dense time (``period`` None; ``t`` strictly increasing) or
    discrete time."""
    declared = tuple(sig)
    spec = _parsed(formula, period, declared)
    names = _used(formula, declared)
    if period is None:
        out = spec.evaluate(*[[name, np.column_stack([t, sig[name]]).tolist()] for name in names])
    else:
        out = spec.evaluate({"time": t.tolist(), **{name: sig[name].tolist() for name in names}})
    return float(out[0][1])


def rtamt_message(exc: Exception) -> str:
    if isinstance(exc, KeyError):
        return f"unknown signal {exc.args[0]!r}"
    text = str(exc).replace("RTAMT Exception:", "").strip()
    return (text.splitlines() or [type(exc).__name__])[0][:160]


def validate_formula(formula, field: str, period: float = 0.04, names: tuple = SIGNALS) -> str:
    """``formula`` if rtamt parses it over the signals ``names`` and evaluates it on a short
    trace in both dense and discrete time (period ``period``), else a one-line
    :class:`ModelError` naming ``field``."""
    if not isinstance(formula, str) or not formula.strip() or "\x00" in formula:
        raise ModelError(field, formula, allowed(names))
    problem = _formula_problem(formula, float(period), tuple(names))
    if problem is not None:
        raise ModelError(field, formula, problem)
    return formula


@functools.lru_cache(maxsize=256)
def _formula_problem(formula: str, period: float, names: tuple = SIGNALS) -> str | None:
    """What is wrong with ``formula`` (None: nothing), remembered: a scenario validates its
    specs again at every ``replace``."""
    t = np.arange(3) * period
    sig = {name: np.array([1.0, 0.5, 0.25]) for name in names}
    for p in (None, period):
        try:
            value = evaluate_formula(formula, t, sig, p)
        except Exception as exc:
            return f"{allowed(names)} (rtamt: {rtamt_message(exc)})"
        if not math.isfinite(value):
            return allowed(names) + " (it has no finite robustness)"
    return None


def check_scenario_specs(entries, period: float, points: int = N_FEATURES) -> tuple:
    """A scenario's ``[[spec]]`` list (tables ``{name, formula}`` or ``(name, formula)``
    pairs) over the signals of a target of ``points`` points, as a tuple of ``(name,
    formula)`` pairs; a bad entry raises a one-line :class:`ModelError` naming
    ``spec[i].name`` / ``spec[i].formula``."""
    if entries is None or isinstance(entries, (str, bytes, dict)) or not hasattr(entries, "__iter__"):
        raise ModelError("spec", entries, "a list of tables with a name and a formula ([[spec]])")
    out, seen = [], set(BUILTIN_NAMES)
    for i, entry in enumerate(list(entries)):
        where = f"spec[{i}]"
        if isinstance(entry, dict):
            extra = sorted(set(map(str, entry)) - {"name", "formula"})
            if extra:
                raise ModelError(f"{where}.{extra[0]}", entry.get(extra[0]), "only name and formula")
            name, formula = entry.get("name"), entry.get("formula")
        elif isinstance(entry, (tuple, list)) and len(entry) == 2:
            name, formula = entry
        else:
            raise ModelError(where, entry, "a table with a name and a formula")
        if not isinstance(name, str) or not _NAME.match(name) or name in seen:
            raise ModelError(
                f"{where}.name",
                name,
                "a new name (a letter, then letters, digits or _; not " + ", ".join(sorted(seen)) + ")",
            )
        seen.add(name)
        out.append((name, validate_formula(formula, f"{where}.formula", period, signal_names(points))))
    return tuple(out)
