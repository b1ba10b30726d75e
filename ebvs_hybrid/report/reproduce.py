"""Reproduce the seed's §5 (Fig. 6–11) as PNG figures and one self-contained HTML page (the runner).

:func:`reproduce` runs both paper scenarios (``paper-5.1``, ``paper-5.2``) with every
strategy of :class:`~ebvs_hybrid.hybrid.automaton.Strategy` on one engine, saves every figure of
:mod:`ebvs_hybrid.report.figures` as PNG and writes ``report.html`` with the PNGs embedded as
``data:image/png;base64`` URIs (no external assets) and a results table per experiment.
Every file is written atomically (temporary file in the same directory, then ``os.replace``).

Beyond the paper, the report has more sections:

- ``comparison``: all strategies side by side on both paper scenarios (outcome, events, OFF
  intervals, images processed, time to converge, final error, smallest border margin,
  prediction error, and the data load of a frame camera against an event camera,
  :mod:`ebvs_hybrid.analysis.dataload`);
- ``triggers``: ``ebvs compare``'s rows (:mod:`ebvs_hybrid.analysis.compare`) for
  ``compare_runs`` perturbed starts of both paper scenarios: the region and trigger rules
  against periodic IBVS at the same image budget, the Pareto figure and the verdicts of
  :mod:`ebvs_hybrid.report.compare_page`; rows in ``compare_<scenario>.csv``;
- ``sweep``: a small Monte Carlo sweep (:func:`ebvs_hybrid.analysis.sweep.sweep`, ``sweep_runs``
  perturbed starts × the strategies the batch runs in one frame loop, :func:`array_path_strategies`
  (every strategy, the trigger rules included), sampled engine) per paper scenario,
  summarised per strategy; the rows are written to ``sweep_<scenario>.csv``;
- ``robustness``: pixel noise × focal-length error (:mod:`ebvs_hybrid.servo.uncertainty`) on
  ``paper-5.2`` (:func:`robustness_rows`, sampled engine): success rate and final error per
  strategy of the sweep and condition; rows in ``robustness_<scenario>.csv``;
- ``basin-map``: the basin map of each paper scenario (:mod:`ebvs_hybrid.analysis.basin`):
  how ``ibvs`` and the seed's strategy end over a small grid of offsets of two joints;
  cells in ``basin_<scenario>.csv``;
- ``moving-target``: the scenario whose plate is pushed during OFF_PREDICT
  (:mod:`ebvs_hybrid.model.moving_target`), every strategy with its prediction error.

The sizes (``sweep_runs``, ``compare_runs``, ``robustness_runs``, ``noise_levels``, ``focal_errors``) are
parameters so that tests can run a tiny report.

Example
-------
>>> from ebvs_hybrid.report.reproduce import reproduce
>>> reproduce("out/reproduce", engine="sampled")  # doctest: +SKIP
PosixPath('out/reproduce/report.html')
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
from pathlib import Path

import numpy as np

from ebvs_hybrid.engines import Engine
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.files import write_atomic
from ebvs_hybrid.hybrid.automaton import Strategy
from ebvs_hybrid.report import paper_page
from ebvs_hybrid.report.event_page import event_camera_section
from ebvs_hybrid.report.paper_figures import Experiment, Shot, experiment_figures, moving_figures
from ebvs_hybrid.report.stats import prediction_error
from ebvs_hybrid.scenario.perturbation import draw_valid_perturbations

__all__ = ["reproduce", "EXPERIMENTS", "robustness_rows", "ROBUSTNESS_COLUMNS"]

#: The paper experiments: scenario, the seed's section and title, the seed's figures (3D,
#: image, velocity), the seed's own strategy.
EXPERIMENTS = (
    Experiment("paper-5.1", "§5.1", "Experiment without features' prediction", ("6", "7", "8–9"), "hold"),
    Experiment(
        "paper-5.2",
        "§5.2",
        "Experiment with features' prediction",
        ("10", "11", "8–9, which the seed shows for §5.1 only"),
        "predict",
    ),
)


ROBUSTNESS_COLUMNS = (
    "scenario",
    "pixel_noise_px",
    "focal_error",
    "run",
    "strategy",
    "outcome",
    "converged",
    "n_events",
    "images_processed",
    "t_converge",
    "final_error_px",
    "prediction_error_px",
)


def robustness_rows(
    scenario="paper-5.2",
    noise_levels=(0.0, 0.5, 1.0, 2.0),
    focal_errors=(-0.1, 0.0, 0.1),
    runs: int = 3,
    strategies=None,
    engine: str = "sampled",
    seed: int = 0,
    scale: float = 0.5,
    given: dict | None = None,
) -> list[dict]:
    """Runs of ``scenario`` under every pixel noise σ (px) × focal-length error δ (the
    controller's ``fx, fy`` are ``(1 + δ)`` times the true ones) × start × strategy.

    Start 0 is the scenario's own ``q0``; starts ``1 … runs-1`` are perturbed as in a sweep
    (:func:`ebvs_hybrid.scenario.perturbation.draw_valid_perturbations` with ``seed`` and ``scale``:
    an invalid draw redrawn); the noise of start ``i`` is drawn with ``noise_seed = i``. A
    perturbed start still invalid after the redraws is left out. Returns rows with the keys :data:`ROBUSTNESS_COLUMNS`.
    ``given``: strategy → the result of ``simulate(scenario, strategy, engine=engine)``, taken
    for the run that is exactly the scenario (start 0 under the scenario's own uncertainty).
    """
    from ebvs_hybrid.analysis.sweep import parse_strategies
    from ebvs_hybrid.engines.api import simulate
    from ebvs_hybrid.scenario.definition import load_scenario

    sc = load_scenario(scenario)
    if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or runs < 1:
        raise ModelError("runs", runs, "an integer >= 1")
    strategies = parse_strategies([x.value for x in Strategy] if strategies is None else strategies)
    draws = draw_valid_perturbations(sc, runs, seed, scale)
    starts = [(0, sc)] + [
        (i, sc.replace(q0=sc.q0 + np.radians(draws.dq[i]))) for i in range(1, runs) if not draws.invalid[i]
    ]
    rows = []
    for sigma in noise_levels:
        for delta in focal_errors:
            for i, sc_i in starts:
                unc = dataclasses.replace(
                    sc_i.uncertainty, pixel_noise_px=float(sigma), focal_error=float(delta), noise_seed=i
                )
                sc_run = sc_i.replace(uncertainty=unc)
                own = given if i == 0 and unc == sc.uncertainty else None  # the scenario's own run
                for s in strategies:
                    r = own[s] if own and s in own else simulate(sc_run, strategy=s, engine=engine)
                    m = r.metrics
                    rows.append(
                        {
                            "scenario": sc.name,
                            "pixel_noise_px": float(sigma),
                            "focal_error": float(delta),
                            "run": i,
                            "strategy": s,
                            "outcome": m["outcome"],
                            "converged": bool(m["converged"]),
                            "n_events": int(m["n_events"]),
                            "images_processed": int(m["images_processed"]),
                            "t_converge": float(m["t_final"]) if m["converged"] else math.nan,
                            "final_error_px": float(m["final_error_px"]),
                            "prediction_error_px": (lambda e: math.nan if e is None else float(e))(prediction_error(r)),
                        }
                    )
    return rows


def _rows_csv(rows, columns) -> bytes:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(columns)
    for r in rows:
        w.writerow([repr(r[c]) if isinstance(r[c], float) else r[c] for c in columns])
    return buf.getvalue().encode("utf-8")


def _write_shots(out: Path, shots) -> None:
    for shot in shots:
        write_atomic(out / shot.file, shot.png)


def _run_all(sc, strategies, engine: str, bar, given=None) -> dict:
    """Every strategy on one scenario, the bar advanced per run; a run in ``given``
    (strategy → result, from the same scenario and engine) is taken, not run again."""
    from ebvs_hybrid.engines.api import simulate

    bar.set_description(f"reproduce {sc.name}")
    results = {}
    for s in strategies:
        r = None if given is None else given.get(s)
        results[s] = r if r is not None else simulate(sc, strategy=s, engine=engine)
        bar.update()
    return results


def _run_sweeps(out: Path, runs: int, seed: int, scenarios, strategies, workers: int, bar) -> dict:
    """The small sweep of each scenario (sampled engine); rows also in ``sweep_<name>.csv``."""
    from ebvs_hybrid.analysis.sweep import LocalExecutor, sweep

    rows = {}
    with LocalExecutor(workers) as ex:
        for name in scenarios:
            bar.set_description(f"reproduce sweep {name}")
            rows[name] = sweep(
                name, runs, seed, strategies, out / f"sweep_{name}.csv", executor=ex, progress=False, engine="sampled"
            )
            bar.update(runs * len(strategies))
    return rows


def _check(engine, out_dir, sweep_runs, robustness_runs, falsify_budget, compare_runs=0) -> tuple[str, Path]:
    try:
        engine = Engine(engine).value
    except ValueError:
        raise ModelError("engine", engine, "one of " + ", ".join(e.value for e in Engine)) from None
    for key, val in (
        ("sweep_runs", sweep_runs),
        ("robustness_runs", robustness_runs),
        ("falsify_budget", falsify_budget),
        ("compare_runs", compare_runs),
    ):
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < 0:
            raise ModelError(key, val, "an integer >= 0")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ModelError("out_dir", str(out), "a directory (it exists and is a file)")
    return engine, out


def _paper_sections(
    out: Path, engine: str, strategies, bar, given=None, basin: tuple | None = None
) -> tuple[list[str], dict]:
    """The paper experiments, the side-by-side comparison and (``basin``: the arguments of
    :func:`_basins`) the basin maps; their PNGs written. ``given``: scenario name → strategy
    → result already run on ``engine`` (taken, not run again)."""
    from ebvs_hybrid.scenario.definition import load_scenario

    sections, paper = [], {}
    for exp in EXPERIMENTS:
        sc = load_scenario(exp.scenario)
        results = _run_all(sc, strategies, engine, bar, (given or {}).get(exp.scenario))
        shots: dict[str, Shot] = experiment_figures(exp, sc, results)
        _write_shots(out, shots.values())
        sections.append(paper_page.experiment_section(exp, sc, results, engine, shots))
        paper[exp.scenario] = (exp.section, sc, results)
    sections.append(paper_page.comparison_section(paper, engine))
    if basin is not None:
        grid, range_deg, joints = basin
        sections.append(_basins(out, grid, range_deg, joints, bar))
    return sections, paper


def _triggers(out: Path, runs: int, seed: int, workers: int, bar) -> str:
    """``ebvs compare``'s rows (:func:`~ebvs_hybrid.analysis.compare.compare`, no delay sweep)
    for both paper scenarios; per scenario the rows in ``compare_<name>.csv`` and the Pareto
    figure in ``compare_<name>.png``."""
    from ebvs_hybrid.analysis.compare import compare, write_csv
    from ebvs_hybrid.analysis.executors import LocalExecutor
    from ebvs_hybrid.report.compare_page import pareto_png

    compared = {}
    with LocalExecutor(workers) as ex:
        for exp in EXPERIMENTS:
            bar.set_description(f"reproduce triggers {exp.scenario}")
            rows = compare(exp.scenario, runs, seed, delays=(), executor=ex)
            file = f"compare_{exp.scenario}.csv"
            write_csv(rows, out / file)
            caption = f"{exp.section}: images processed against time to converge ({runs} starts, seed {seed})"
            shot = Shot(
                f"compare_{exp.scenario}.png", caption, pareto_png(rows, exp.scenario, dpi=150)
            )  # 1350 px wide, as the others
            _write_shots(out, [shot])
            compared[exp.scenario] = (exp.section, rows, shot, file)
    return paper_page.trigger_section(compared, runs, seed)


def _robustness(out: Path, scenario, runs, noise_levels, focal_errors, strategies, seed, bar, given=None) -> str:
    from ebvs_hybrid.scenario.definition import load_scenario

    bar.set_description(f"reproduce robustness {scenario}")
    rows = robustness_rows(
        scenario, noise_levels, focal_errors, runs, strategies, engine="sampled", seed=seed, given=given
    )
    bar.update(len(rows))
    file = f"robustness_{load_scenario(scenario).name}.csv"
    write_atomic(out / file, _rows_csv(rows, ROBUSTNESS_COLUMNS))
    return paper_page.robustness_section(rows, scenario, file, runs, noise_levels, focal_errors, strategies)


def _moving(out: Path, name: str, engine: str, strategies, bar) -> str:
    from ebvs_hybrid.scenario.definition import load_scenario

    sc = load_scenario(name)
    results = _run_all(sc, strategies, engine, bar)
    shots = moving_figures(results, sc)
    _write_shots(out, shots)
    return paper_page.moving_section(sc, results, engine, shots)


def _basin_args(basin):
    """``basin`` = (G, ±deg, joints) checked (before any work), or None."""
    if basin is None:
        return None
    from ebvs_hybrid.analysis.basin import check_grid, check_joints, check_range

    grid, range_deg, joints = basin
    return (
        check_grid(grid, "basin grid"),
        check_range(range_deg, "basin range"),
        check_joints(joints, 7, "basin joints"),
    )


def _basins(out: Path, grid: int, range_deg: float, joints, bar) -> str:
    """The basin map of each paper scenario (:mod:`ebvs_hybrid.analysis.basin`, sampled engine):
    ``ibvs`` and the seed's strategy over a ``grid × grid`` grid of offsets of ``joints``; per
    scenario the figures ``basin_<scenario>_<strategy>.png`` and the cells ``basin_<scenario>.csv``."""
    from ebvs_hybrid.analysis.basin import basin, basin_csv
    from ebvs_hybrid.report.basin_map import basin_pngs, basin_section

    maps = []
    for exp in EXPERIMENTS:
        bar.set_description(f"reproduce basin {exp.scenario}")
        strategies = list(dict.fromkeys(["ibvs", exp.seed_strategy]))
        b = basin(exp.scenario, joints, range_deg, grid, strategies, engine="sampled")
        shots = {s: (f"basin_{exp.scenario}_{s}.png", png) for s, png in basin_pngs(b).items()}
        for file, png in shots.values():
            write_atomic(out / file, png)
        csv_file = f"basin_{exp.scenario}.csv"
        write_atomic(out / csv_file, basin_csv(b))
        maps.append((exp.section, b, shots, csv_file))
        bar.total += grid * grid * len(strategies)  # the runs counted as they are made
        bar.update(grid * grid * len(strategies))
    return basin_section(maps, grid, range_deg, joints)


def _event_args(event_camera, strategies, moving_target) -> tuple | None:
    """``event_camera`` = (scenario, strategies or None, moving strategies) checked before any work."""
    if event_camera is None:
        return None
    from ebvs_hybrid.analysis.sweep import parse_strategies
    from ebvs_hybrid.scenario.definition import load_scenario

    scenario, mine, moving = event_camera
    load_scenario(scenario)
    mine = strategies if mine is None else parse_strategies(list(mine))
    moving = [] if moving_target is None else parse_strategies(list(moving))
    return scenario, list(mine), list(moving)


def _event_camera(out: Path, events: tuple, moving_target, bar) -> str:
    scenario, strategies, moving = events
    bar.set_description(f"reproduce event camera {scenario}")
    seed = {e.scenario: e.seed_strategy for e in EXPERIMENTS}.get(scenario, strategies[0])
    html = event_camera_section(out, scenario, strategies, seed, moving_target, moving)
    bar.update(len(strategies) + 2 * len(moving))
    return html


def falsified_rows(scenario: str, strategies, spec: str, budget: int, seed: int) -> list[dict]:
    """Per strategy, the least robust start for ``spec`` that CMA-ES finds in ``budget`` runs
    (:func:`ebvs_hybrid.analysis.falsify.falsify`, sampled engine, the default box of ±3 σ per
    joint, seed ``seed``), with the run from that start (outcome, events) and its scenario;
    ``falsification`` None when no start the search tried was valid."""
    from ebvs_hybrid.analysis.falsify import falsify, worst_scenario
    from ebvs_hybrid.engines.api import simulate
    from ebvs_hybrid.scenario.definition import load_scenario

    q0 = load_scenario(scenario).q0
    rows = []
    for s in strategies:
        try:
            f = falsify(scenario, s, spec, budget=budget, seed=seed, engine="sampled")
        except ModelError as exc:
            if exc.field != "budget":
                raise
            rows.append({"strategy": s, "falsification": None, "file": None})  # every start tried was invalid
            continue
        worst = worst_scenario(f)
        r = simulate(worst, strategy=s, engine="sampled")
        rows.append(
            {
                "strategy": s,
                "falsification": f,
                "scenario": worst,
                "dq_deg": np.degrees(f.q0 - q0),
                "outcome": r.metrics["outcome"],
                "n_events": int(r.metrics["n_events"]),
                "min_border_margin_px": r.metrics["min_border_margin_px"],
                "file": f"falsified_{scenario}_{s}.toml",
            }
        )
    return rows


def _falsification(out: Path, scenario: str, strategies, spec: str, budget: int, seed: int, bar) -> str:
    from ebvs_hybrid.scenario.definition import scenario_to_toml

    rows = []
    for s in strategies:
        bar.set_description(f"reproduce falsify {scenario} {s}")
        rows += falsified_rows(scenario, [s], spec, budget, seed)
        bar.update(budget)
    for row in rows:
        if row["file"] is not None:
            write_atomic(out / row["file"], scenario_to_toml(row["scenario"]))
    return paper_page.falsification_section(rows, scenario, spec, budget, seed)


def array_path_strategies(strategies) -> list[str]:
    """The strategies :func:`~ebvs_hybrid.simulate_batch` runs in one frame loop on the paper
    scenarios (not start by start: :func:`~ebvs_hybrid.engines.sampled.batch.runs_start_by_start`)."""
    from ebvs_hybrid.engines.sampled.batch import runs_start_by_start
    from ebvs_hybrid.scenario.definition import load_scenario

    sc = load_scenario(EXPERIMENTS[0].scenario)
    return [s for s in strategies if not runs_start_by_start(sc, s)]


def reproduce(
    out_dir,
    engine="continuous",
    *,
    sweep_runs: int = 24,
    sweep_seed: int = 1,
    sweep_scenarios=("paper-5.1", "paper-5.2"),
    robustness_scenario: str = "paper-5.2",
    robustness_runs: int = 3,
    noise_levels=(0.0, 0.5, 1.0, 2.0),
    focal_errors=(-0.1, 0.0, 0.1),
    moving_target: str | None = "moving-target",
    falsify_budget: int = 40,
    falsify_scenario: str = "paper-5.1",
    falsify_spec: str = "visible",
    compare_runs: int = 4,
    compare_seed: int = 0,
    basin=(20, 25.0, (2, 4)),
    event_camera: tuple | None = ("paper-5.2", None, ("predict", "odometry")),
    workers: int = 1,
    progress: bool = False,
    paper_results: dict | None = None,
) -> Path:
    """Run ``paper-5.1`` and ``paper-5.2`` × every strategy on ``engine``, save every figure as
    PNG in ``out_dir`` and write ``out_dir/report.html`` (self-contained).

    Figures per experiment: the 3D paths (seed Fig. 6 / 10) and, per strategy, Fig. 7 / 11,
    8, 9 and, for the seed's strategy, the hybrid time domain; then the sections beyond the
    paper (module docstring), each left out by a size of 0 or None: ``compare_runs`` starts
    (seed ``compare_seed``); a sweep of ``sweep_runs`` starts of each of ``sweep_scenarios``
    (seed ``sweep_seed``, ``workers`` processes); ``noise_levels`` (px) × ``focal_errors``
    with ``robustness_runs`` starts of ``robustness_scenario``; ``moving_target`` on
    ``engine``; per strategy the least robust start for ``falsify_spec`` of
    ``falsify_scenario`` in ``falsify_budget`` runs (``falsified_<scenario>_<strategy>.toml``);
    ``basin``: (G, ±deg, joints) of :func:`_basins`; ``event_camera``: (scenario, its
    strategies or None for all, the strategies run on ``moving_target`` with both sensors) of
    :func:`~ebvs_hybrid.report.event_page.event_camera_section`. All but the paper runs and
    the moving target on the sampled engine. ``progress``: on stderr, naming the section.
    ``paper_results``: scenario name → strategy → the result of ``simulate(scenario,
    strategy, engine=engine)`` already at hand (``ebvs demo`` has them), not run again.
    Returns the path of the report.
    """
    from ebvs_hybrid.analysis.sweep import INVALID_START
    from ebvs_hybrid.progress import bar as progress_bar

    engine, out = _check(engine, out_dir, sweep_runs, robustness_runs, falsify_budget, compare_runs)
    basin = _basin_args(basin)
    out.mkdir(parents=True, exist_ok=True)
    strategies = [s.value for s in Strategy]
    # The sweep, robustness and falsification study what the array path runs (all but delays).
    studied = array_path_strategies(strategies)
    do_sweep = bool(sweep_runs and sweep_scenarios)
    do_robust = bool(robustness_runs and noise_levels and focal_errors)
    total = len(strategies) * (len(EXPERIMENTS) + (moving_target is not None))
    total += do_sweep * sweep_runs * len(studied) * len(sweep_scenarios)
    total += do_robust * robustness_runs * len(noise_levels) * len(focal_errors) * len(studied)
    total += falsify_budget * len(studied)
    events = _event_args(event_camera, strategies, moving_target)
    total += 0 if events is None else len(events[1]) + 2 * len(events[2])
    with progress_bar(total=total, desc="reproduce", unit="run", show=progress) as bar:
        sections, paper = _paper_sections(out, engine, strategies, bar, paper_results, basin)
        if compare_runs:
            sections.append(_triggers(out, compare_runs, compare_seed, workers, bar))
        if do_sweep:
            rows = _run_sweeps(out, sweep_runs, sweep_seed, sweep_scenarios, studied, workers, bar)
            sections.append(paper_page.sweep_section(rows, sweep_runs, sweep_seed, studied, INVALID_START))
        if do_robust:
            args = (robustness_scenario, robustness_runs, noise_levels, focal_errors, studied, sweep_seed)
            own = paper.get(robustness_scenario) if engine == Engine.SAMPLED.value else None  # run once
            sections.append(_robustness(out, *args, bar, None if own is None else own[2]))
        if moving_target is not None:
            sections.append(_moving(out, moving_target, engine, strategies, bar))
        if falsify_budget:
            sections.append(
                _falsification(out, falsify_scenario, studied, falsify_spec, falsify_budget, sweep_seed, bar)
            )
        if events is not None:
            sections.append(_event_camera(out, events, moving_target, bar))
    write_atomic(out / "report.html", paper_page.page(engine, strategies, sections).encode("utf-8"))
    return out / "report.html"
