"""The rows of a sweep: their columns and how one perturbed start (or a batch of them) becomes rows.

One row per (run, strategy), with exactly the columns of :data:`COLUMNS` (see
:mod:`ebvs_hybrid.analysis.sweep` for their meaning). A drawn start the scenario rejects is a
row with outcome :data:`INVALID_START`, its counts empty (None) and its float metrics NaN.

>>> COLUMNS[:4]
['run', 'strategy', 'converged', 'outcome']
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
from pathlib import Path

import numpy as np

from ebvs_hybrid.engines import Engine
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.hybrid.automaton import Strategy
from ebvs_hybrid.hybrid.metrics import INVALID_START
from ebvs_hybrid.scenario.perturbation import invalid_reason
from ebvs_hybrid.scenario.spec_grammar import ROBUSTNESS_COLUMNS

__all__ = [
    "BOOL_COLUMNS",
    "COLUMNS",
    "DQ_COLUMNS",
    "FLOAT_COLUMNS",
    "INT_COLUMNS",
    "INVALID_START",
    "N_JOINTS",
    "OPTIONAL_COLUMNS",
    "STR_COLUMNS",
    "cached_scenario",
    "run_batch_rows",
    "run_one",
    "scenario_fingerprint",
    "scenario_key",
]

N_JOINTS = 7
DQ_COLUMNS = [f"dq{i + 1}_deg" for i in range(N_JOINTS)]
INT_COLUMNS = ["run", "n_events", "off_intervals", "images_processed"]
BOOL_COLUMNS = ["converged"]
STR_COLUMNS = ["strategy", "outcome", "invalid_reason"]
FLOAT_COLUMNS = [
    "t_converge",
    "final_error_px",
    "min_border_margin_px",
    "min_inter_event_time",
    *DQ_COLUMNS,
    "dq_norm_deg",
    *ROBUSTNESS_COLUMNS,
]
COLUMNS = [
    "run",
    "strategy",
    "converged",
    "outcome",
    "n_events",
    "off_intervals",
    "images_processed",
    "t_converge",
    "final_error_px",
    "min_border_margin_px",
    "min_inter_event_time",
    *DQ_COLUMNS,
    "dq_norm_deg",
    *ROBUSTNESS_COLUMNS,
    "invalid_reason",  # why the scenario rejected the start (invalid_start rows), else empty
]
OPTIONAL_COLUMNS = {*ROBUSTNESS_COLUMNS, "invalid_reason"}  # NaN when a file has not got them


@functools.lru_cache(maxsize=16)
def _load(key: str, stamp):
    from ebvs_hybrid.scenario.definition import load_scenario

    return load_scenario(key)


@functools.lru_cache(maxsize=16)
def _loaded_fingerprint(key: str, stamp) -> str:
    return scenario_fingerprint(_load(key, stamp))


def _stamp(key: str):
    try:
        st = os.stat(key)
        return (st.st_mtime_ns, st.st_size, st.st_ino)
    except (OSError, ValueError):  # a built-in name
        return None


def cached_scenario(key: str, expect: str | None = None):
    """The scenario a key names, loaded once per process (workers reload it from the key)
    and again when its file changes (size or modification time): an edited file is never
    simulated from a stale copy. ``expect``: the :func:`scenario_fingerprint` the sweep
    planned with; a scenario that differs (its file edited since) is refused with one
    :class:`ModelError`, so that no row of another scenario is made."""
    stamp = _stamp(key)
    sc = _load(key, stamp)
    if expect is not None and _loaded_fingerprint(key, stamp) != expect:
        raise ModelError(
            "scenario",
            key,
            f"the scenario the sweep planned ({expect}); the file changed during the sweep (now "
            f"{_loaded_fingerprint(key, stamp)}): the rows so far are kept in the journal; restore the file "
            "and run again with --resume, or delete the journal",
        )
    return sc


def scenario_fingerprint(sc) -> str:
    """``"<name> sha256:<16 hex digits>"``: the scenario's name and the SHA-256 of its exact
    TOML export (:func:`~ebvs_hybrid.scenario.definition.scenario_to_toml`), so an edited
    file differs.

    >>> from ebvs_hybrid.scenario.definition import load_scenario
    >>> scenario_fingerprint(load_scenario("paper-5.1")).split()[0]
    'paper-5.1'
    """
    from ebvs_hybrid.scenario.definition import scenario_to_toml

    digest = hashlib.sha256(scenario_to_toml(sc).encode("utf-8", "surrogatepass")).hexdigest()[:16]
    return f"{sc.name} sha256:{digest}"


def scenario_key(scenario) -> str:
    """A picklable name for a scenario: a built-in name as is, a file as an absolute path
    (so a worker in another directory finds it)."""
    from ebvs_hybrid.scenario.definition import Scenario, scenario_names

    if isinstance(scenario, Scenario):
        raise ModelError("scenario", scenario.name, "a built-in scenario name or a .toml path (workers reload it)")
    text = str(scenario)
    if text in scenario_names():
        return text
    return str(Path(text).resolve())


def _nan(x) -> float:
    return float("nan") if x is None else float(x)


def _invalid_fields(reason: str) -> dict:
    """The cells of an ``invalid_start`` row: nothing was simulated; ``reason`` says why."""
    row = dict(
        invalid_reason=reason,
        converged=False,
        outcome=INVALID_START,
        n_events=None,
        off_intervals=None,
        images_processed=None,
        t_converge=math.nan,
        final_error_px=math.nan,
        min_border_margin_px=math.nan,
        min_inter_event_time=math.nan,
    )
    row.update(dict.fromkeys(ROBUSTNESS_COLUMNS, math.nan))
    return row


def _finish(row: dict, dq: np.ndarray) -> dict:
    """Add the perturbation columns (degrees) and order the row as :data:`COLUMNS`."""
    for name, v in zip(DQ_COLUMNS, dq):
        row[name] = float(v)
    row["dq_norm_deg"] = float(np.linalg.norm(dq))
    return {k: row[k] for k in COLUMNS}


def run_one(
    scenario,
    run: int,
    q0,
    strategy: str,
    engine: str = "sampled",
    backend: str = "auto",
    specs: bool = False,
    expect: str | None = None,
) -> dict:
    """Simulate one perturbed start and return its row (:data:`COLUMNS`).

    ``scenario`` is a built-in name or a TOML path (loaded once per process and cached);
    ``q0`` the start in radians. A start the scenario rejects gives an ``invalid_start`` row.
    ``expect``: the scenario's fingerprint as the sweep planned it (:func:`cached_scenario`).
    """
    from ebvs_hybrid.analysis.specs import robustness_columns
    from ebvs_hybrid.engines.api import simulate

    sc = cached_scenario(str(scenario), expect)
    q0 = np.asarray(q0, dtype=float)
    dq = np.degrees(q0 - sc.q0)
    row = {"run": int(run), "strategy": str(Strategy(strategy).value)}
    try:
        sc_run = sc.replace(q0=q0)
    except ModelError as exc:
        row.update(_invalid_fields(invalid_reason(sc, q0) or str(exc)))
        return _finish(row, dq)
    res = simulate(sc_run, strategy=strategy, engine=engine, backend=backend)
    # specs: monitor the built-in specifications (the robustness_<name> columns; NaN otherwise)
    row.update(robustness_columns(res, sc_run) if specs else dict.fromkeys(ROBUSTNESS_COLUMNS, math.nan))
    m = res.metrics
    row.update(_metric_fields(lambda k: m[k]))
    return _finish(row, dq)


def _metric_fields(metric) -> dict:
    """The cells of a simulated row from ``metric(name)``: a single run's ``result.metrics[name]``
    or run ``i``'s ``simulate_batch(...).metrics[name][i]`` (the same values, bit for bit)."""
    converged = bool(metric("converged"))
    outcome = metric("outcome")
    return dict(
        invalid_reason="",
        converged=converged,
        outcome=str(getattr(outcome, "value", outcome)),
        n_events=int(metric("n_events")),
        off_intervals=int(metric("off_intervals")),
        images_processed=int(metric("images_processed")),
        t_converge=float(metric("t_final")) if converged else math.nan,
        final_error_px=_nan(metric("final_error_px")),
        min_border_margin_px=_nan(metric("min_border_margin_px")),
        min_inter_event_time=_nan(metric("min_inter_event_time")),
    )


def run_batch_rows(
    scenario,
    runs,
    q0s,
    strategy: str,
    engine: str = "sampled",
    backend: str = "auto",
    specs: bool = False,
    expect: str | None = None,
) -> list[dict]:
    """The rows :func:`run_one` gives for ``runs`` (their starts ``q0s``, radians): on the
    sampled engine computed together by :func:`ebvs_hybrid.simulate_batch` (the same
    numbers, bit for bit, as the single runs); on the continuous engine one after the other
    in this process (the scenario, the compiled kernel and the goal pose are built once per
    process: a run's set-up is its own model and automaton)."""
    if engine == Engine.CONTINUOUS.value:
        return [run_one(scenario, run, q0, strategy, engine, backend, specs, expect) for run, q0 in zip(runs, q0s)]
    from ebvs_hybrid.analysis.specs import robustness_columns
    from ebvs_hybrid.engines.api import simulate
    from ebvs_hybrid.engines.sampled.batch import simulate_batch

    sc = cached_scenario(str(scenario), expect)
    q0s = np.asarray(q0s, dtype=float).reshape(len(runs), -1)
    b = simulate_batch(sc, q0=q0s, strategy=strategy, backend=backend)
    strategy = str(Strategy(strategy).value)
    rows = []
    for i, run in enumerate(runs):
        row = {"run": int(run), "strategy": strategy}
        if not b.valid[i]:
            row.update(_invalid_fields(invalid_reason(sc, q0s[i]) or "rejected by the scenario"))
        else:
            if specs:  # the batch keeps no arc: replay the run for the specs (tens of times a batch run's cost)
                sc_run = sc.replace(q0=q0s[i])
                res = simulate(sc_run, strategy=strategy, engine="sampled", backend=backend)
                row.update(robustness_columns(res, sc_run))
            else:
                row.update(dict.fromkeys(ROBUSTNESS_COLUMNS, math.nan))
            row.update(_metric_fields(lambda k, i=i: b.metrics[k][i]))
        rows.append(_finish(row, np.degrees(q0s[i] - sc.q0)))
    return rows
