"""The ``ebvs`` sub-commands: one function per command, called with the parsed arguments; each returns the exit status."""

from __future__ import annotations

import sys
from pathlib import Path

from ebvs_hybrid.cli.args import int_arg, out_dir, progress, scenario_from_args
from ebvs_hybrid.cli.output import crossings_csv, dumps, format_table, trajectory_csv
from ebvs_hybrid.errors import ModelError, printable
from ebvs_hybrid.files import atomic_files, write_atomic
from ebvs_hybrid.hybrid.automaton import Strategy


# ----------------------------------------------------------------------------- commands
def cmd_scenarios(a):
    from ebvs_hybrid.scenario.definition import load_scenario, scenario_names

    rows = []
    for name in scenario_names():
        sc = load_scenario(name)
        rows.append({"name": name, "description": sc.description, "frame_period_s": sc.frame_period, "lambda": sc.lam})
    if a.json:
        print(dumps(rows))
    else:
        for r in rows:
            print(f"{r['name']:<14} {printable(r['description'])}")
    return 0


def cmd_scenario_export(a):
    from ebvs_hybrid.scenario.definition import load_scenario, scenario_to_toml

    sys.stdout.write(scenario_to_toml(load_scenario(a.name)))
    return 0


def cmd_simulate(a):
    from ebvs_hybrid.analysis.event_stream import event_camera_metrics
    from ebvs_hybrid.engines.api import simulate

    out = out_dir(a.out)
    sc = scenario_from_args(a)
    r = simulate(sc, strategy=a.strategy, engine=a.engine, backend=a.backend)
    m = r.metrics
    if out is not None:  # all the files or none
        with atomic_files(out) as stage:
            # the event camera's stream as events.aedat4 (dv-processing's writer, LZ4)
            m = {**m, **event_camera_metrics(r, stage / "events.aedat4" if sc.sensor.is_event_camera else None)}
            write_atomic(stage / "metrics.json", dumps(m) + "\n")
            write_atomic(stage / "trajectory.csv", trajectory_csv(r))
            write_atomic(stage / "crossings.csv", crossings_csv(r))
    else:
        m = {**m, **event_camera_metrics(r)}
    extra = {}
    if a.diagnostics:
        extra["diagnostics"] = r.diagnostics
    if a.certificates:
        from ebvs_hybrid.analysis.certificates import certificates

        extra["certificates"] = certificates(r, sc)
    if a.json:
        print(dumps({**m, **extra}))
    else:
        print(format_table([m]))
        if "event_camera_events" in m:
            e = m["tracker_error_px"]
            print(
                f"event camera: {m['event_camera_events']} events, {m['event_camera_bytes']} bytes (AEDAT4, LZ4), "
                f"tracker error max {e['max']:.2f} px, rms {e['rms']:.2f} px, {m['motion_wakes']} motion wakes"
            )
        for value in extra.values():
            print(dumps(value))
    return 0


def cmd_demo(a):
    """Both paper scenarios × every strategy × both engines as a table, then the report."""
    from ebvs_hybrid.engines.api import simulate
    from ebvs_hybrid.progress import bar

    runs = [
        (name, engine, strategy.value)
        for name in ("paper-5.1", "paper-5.2")
        for engine in ("continuous", "sampled")
        for strategy in Strategy
    ]
    rows = []
    continuous: dict = {}  # the report's paper runs (continuous engine): taken, not run again
    with bar(runs, desc="demo: the paper scenarios", unit="run", show=progress(a)) as runs_shown:
        for name, engine, strategy in runs_shown:
            r = simulate(name, strategy=strategy, engine=engine)
            rows.append(r.metrics)
            if engine == "continuous":
                continuous.setdefault(name, {})[strategy] = r
    print(format_table(rows), flush=True)
    kw = dict(engine="continuous", progress=progress(a), paper_results=continuous)
    print(f"report: {_reproduce_whole(Path('out/reproduce'), kw)}")
    return 0


def cmd_reproduce(a):
    """Both paper experiments × all strategies: PNG figures and a self-contained report.html."""
    out = out_dir(a.out)
    print(_reproduce_whole(out, dict(engine=a.engine, progress=progress(a))))
    return 0


def _reproduce_whole(out: Path, kw: dict) -> Path:
    """:func:`~ebvs_hybrid.report.reproduce.reproduce` into a staging directory, its files
    moved into ``out`` only once the report is complete (Ctrl-C leaves ``out`` as it was)."""
    from ebvs_hybrid.report.reproduce import reproduce

    with atomic_files(out) as stage:
        report = reproduce(stage, **kw)
    return out / Path(report).name


def cmd_sweep(a):
    """``ebvs sweep``: Monte Carlo over perturbed starts (see :mod:`ebvs_hybrid.analysis.sweep`)."""
    import time

    from ebvs_hybrid.analysis.sweep import (
        check_out,
        check_sweep_size,
        parse_strategies,
        scenario_key,
        sweep_to_file,
    )
    from ebvs_hybrid.scenario.definition import load_scenario
    from ebvs_hybrid.scenario.perturbation import check_scale

    n = int_arg("--n", a.n, 1)
    seed = int_arg("--seed", a.seed, 0)
    strategies = parse_strategies(a.strategies)
    check_sweep_size(n, len(strategies), "--n")  # only the done flags grow with n
    try:
        scale = check_scale(a.scale)
    except ModelError:
        raise ModelError("--scale", a.scale, "a finite number >= 0") from None
    try:
        check_out(a.out)
    except ModelError as exc:
        raise ModelError("--out", a.out, exc.allowed) from None
    sc = load_scenario(a.scenario)
    key = scenario_key(a.scenario)
    executor = _executor(a)
    t0 = time.perf_counter()
    try:
        tally = sweep_to_file(
            key,
            n,
            seed,
            strategies,
            a.out,
            executor,
            scale=scale,
            engine=a.engine,
            resume=a.resume,
            backend=a.backend,
            specs=a.specs,
            progress=progress(a),
        )
    except ModelError as exc:  # the library's field names are this command's flags
        flag = {"resume": "--resume", "out": "--out", "n": "--n", "scheduler": "--scheduler"}.get(exc.field)
        if flag is None:
            raise
        raise ModelError(flag, exc.value, exc.allowed) from None
    finally:
        executor.close()
    dt = time.perf_counter() - t0
    redrawn = tally.redraws
    parts = []
    for st in strategies:
        valid, k = tally.valid.get(st, 0), tally.converged.get(st, 0)
        parts.append(f"{st} {k}/{valid}" + (f" ({k / valid:.1%})" if valid else ""))
    print(
        f"{printable(sc.name)}: {n} runs x {len(strategies)} strategies, {tally.invalid} invalid start(s) "
        f"({redrawn} invalid draw(s) redrawn); "
        f"success {', '.join(parts)}; wrote {printable(a.out)} in {dt:.1f} s"
    )
    return 0


def _executor(a):
    """The executor of ``--workers`` / ``--scheduler`` (``ebvs sweep``, ``ebvs compare``)."""
    from ebvs_hybrid.analysis.executors import DaskExecutor, LocalExecutor

    if a.scheduler is not None and a.workers is not None:
        raise ModelError("--workers", a.workers, "nothing when --scheduler is given (the cluster has its workers)")
    if a.scheduler is None:
        return LocalExecutor(None if a.workers is None else _workers_arg(a.workers))
    import logging

    logging.getLogger("distributed").setLevel(logging.CRITICAL)  # its reconnection chatter: the error says it
    try:
        return DaskExecutor(a.scheduler)
    except ModelError as exc:
        raise ModelError("--scheduler", a.scheduler, exc.allowed) from None


def _workers_arg(text) -> int:
    """``--workers``: at most one process per core, and what the memory holds."""
    from ebvs_hybrid.analysis.executors import max_workers, worker_limits

    cap = max_workers()
    try:
        return int_arg("--workers", text, 1, cap)
    except ModelError as exc:
        raise ModelError("--workers", text, f"{exc.allowed} ({worker_limits()})") from None


def _utf8(name) -> bool:
    try:
        str(name).encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def cmd_report(a):
    """``ebvs report``: HTML report of a sweep file (see :mod:`ebvs_hybrid.report.study`)."""
    from ebvs_hybrid.report.study import write_report

    for flag, name in (("results", a.results), ("--out", a.out)):
        if name is not None and not _utf8(name):  # the page names its file: it must be text
            raise ModelError(flag, name, "a file name that is valid UTF-8 (rename the file)")
    out = write_report(a.results, a.out, progress=progress(a))
    print(f"wrote {printable(out)}")
    return 0


def cmd_linear(a):
    from ebvs_hybrid.analysis.linear import linear_analysis
    from ebvs_hybrid.scenario.definition import load_scenario

    res = linear_analysis(load_scenario(a.scenario), engine=a.engine, strategy=a.strategy)
    if a.json:
        print(dumps(res))
    else:
        print(
            f"{res['scenario']} {res['engine']}: predicted rate {res['predicted_rate']:.4f} 1/s, "
            f"simulated {res['simulated_rate']:.4f} 1/s ({100 * (res['relative_difference'] or float('nan')):.2f}% apart); "
            f"poles " + ", ".join(f"{p[0]:.4g}" for p in res["poles"])
        )
    return 0


def _sigmas(flag: str, text: str) -> tuple[float, ...]:
    """A comma-separated list of σ in [0, 1) (may be empty)."""
    allowed = "comma-separated numbers in [0, 1)"
    try:
        vals = tuple(float(p) for p in text.split(",") if p.strip())
    except ValueError:
        raise ModelError(flag, text, allowed) from None
    if not all(0.0 <= v < 1.0 for v in vals):  # NaN fails too
        raise ModelError(flag, text, allowed)
    return vals


def _delays(text: str) -> tuple[float, ...]:
    """A comma-separated list of delays in [0, 10] s (may be empty)."""
    allowed = "comma-separated delays in [0, 10] s"
    try:
        vals = tuple(float(p) for p in text.split(",") if p.strip())
    except ValueError:
        raise ModelError("--delays", text, allowed) from None
    if not all(0.0 <= v <= 10.0 for v in vals):
        raise ModelError("--delays", text, allowed)
    return vals


def cmd_compare(a):
    """``ebvs compare``: the region rules ``hold``, ``predict``, ``odometry`` and the trigger rules
    ``threshold``, ``self-triggered`` against periodic IBVS (``ibvs``, ``periodic``) at the same
    image budget (:mod:`ebvs_hybrid.analysis.compare`; the page: :mod:`ebvs_hybrid.report.compare_page`)."""
    from ebvs_hybrid.analysis.compare import compare, verdicts, write_csv
    from ebvs_hybrid.progress import notes
    from ebvs_hybrid.report.compare_page import write_page
    from ebvs_hybrid.scenario.definition import load_scenario

    n = int_arg("--n", a.n, 1)
    seed = int_arg("--seed", a.seed, 0)
    out = out_dir(a.out)
    sigmas, self_sigmas = _sigmas("--sigmas", a.sigmas), _sigmas("--self-sigmas", a.self_sigmas)
    delays = _delays(a.delays)
    sc = load_scenario(a.scenario)
    show = progress(a)
    executor = _executor(a)
    try:
        rows = compare(
            sc,
            n,
            seed,
            sigmas,
            self_sigmas,
            progress=notes(show),
            delays=delays,
            executor=executor,
        )
    except ModelError as exc:  # a scheduler lost mid-run is this command's flag
        if exc.field != "scheduler":
            raise
        raise ModelError("--scheduler", exc.value, exc.allowed) from None
    finally:
        executor.close()
    write_csv(rows, out / "compare.csv")
    command = (
        f"ebvs compare {a.scenario} --n {n} --seed {seed} --sigmas {a.sigmas} --self-sigmas {a.self_sigmas} "
        f"--delays {a.delays}"
    )
    write_page(rows, out / "compare.html", sc.name, n, seed, command)
    for r in rows:
        print(
            f"{r['label']:<22} images {r['images_processed']:7.1f}  converged {r['success_rate']:6.1%}  "
            f"t_converge {r['t_converge_s']:6.3f} s  max delay {r['max_delay_s']:.2f} s"
        )
    for v in verdicts(rows):
        print(f"{v['label']} vs {v['periodic']}: {v['verdict']}")
    print(f"wrote {out / 'compare.csv'} and {out / 'compare.html'}")
    return 0
