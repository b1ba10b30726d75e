"""The ``ebvs`` command.

::

    ebvs scenarios [--json]
    ebvs scenario export NAME
    ebvs simulate NAME|FILE [--strategy S] [--engine {continuous,sampled}] [--backend B] [--json] [--out DIR] [--certificates]
    ebvs check NAME|FILE [--spec NAME|FORMULA] [--json]      (ebvs_hybrid.cli.specs)
    ebvs falsify NAME|FILE --spec NAME --budget N --seed K --out worst.toml [--json]
    ebvs linear | reproduce | sweep | report | demo

S is any registered strategy (``ebvs simulate --help`` lists them: the built-in ibvs, hold,
predict, odometry, predict-fov, and any plug-in of :mod:`ebvs_hybrid.hybrid.strategies`). B is what
computes the numbers (``simulate`` and ``sweep``): ``auto`` (default), ``compiled``,
``reference``, or the sampled engine's ``vm``.

Bad input gets one line on stderr naming the field, the value and what is allowed, and
exit status 2; nothing is written.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import sys
from pathlib import Path

import numpy as np

from ebvs_hybrid.hybrid.automaton import Strategy
from ebvs_hybrid.servo.control import HoldFrame
from ebvs_hybrid.engines import Engine
from ebvs_hybrid.errors import EbvsError, ModelError
from ebvs_hybrid.files import write_atomic
from ebvs_hybrid.servo.prediction import PredictionPath
from ebvs_hybrid.scenario.fields import FIELD

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump) and exit status 2."""

    def error(self, message):
        raise EbvsError(f"{message} (see '{self.prog} --help')")


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o).__name__)


def _finite(x):
    """JSON has no NaN: non-finite floats become null."""
    if isinstance(x, float) and not np.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_finite(v) for v in x]
    return x


def dumps(obj) -> str:
    return json.dumps(_finite(obj), default=_json_default)


def trajectory_csv(r) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    N = r.features.shape[2]
    n = r.q.shape[1]
    w.writerow(
        ["t", "j", "mode"] + [f"q{i + 1}" for i in range(n)]
        + [f"{c}{i + 1}" for i in range(N) for c in "uv"]
        + ["vx", "vy", "vz", "wx", "wy", "wz"]
    )
    for k in range(len(r.t)):
        w.writerow(
            [repr(float(r.t[k])), int(r.j[k]), r.mode[k]]
            + [repr(float(x)) for x in r.q[k]]
            + [repr(float(x)) for x in r.features[k].T.reshape(-1)]
            + [repr(float(x)) for x in r.twist[k]]
        )
    return buf.getvalue()


def crossings_csv(r) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["t", "j", "feature", "region", "direction", "event"])
    for c in r.crossings:
        w.writerow([repr(c.t), c.j, c.feature, c.region, c.direction, int(c.event)])
    return buf.getvalue()


def _out_dir(value: str | None) -> Path | None:
    if value is None:
        return None
    if not value.strip():
        raise ModelError("--out", value, "a directory path (not empty)")
    p = Path(value)
    if p.exists() and not p.is_dir():
        raise ModelError("--out", value, "a directory (it exists and is a file)")
    return p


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
            print(f"{r['name']:<14} {r['description']}")
    return 0


def cmd_scenario_export(a):
    from ebvs_hybrid.scenario.definition import load_scenario, scenario_to_toml

    sys.stdout.write(scenario_to_toml(load_scenario(a.name)))
    return 0


def parse_number(flag: str, text: str | None, lo: float, hi: float) -> float | None:
    """A finite number from the command line, or a one-line error naming the flag."""
    if text is None:
        return None
    try:
        val = float(text)
    except ValueError:
        raise ModelError(flag, text, f"a number in [{lo:g}, {hi:g}]") from None
    if not (np.isfinite(val) and lo <= val <= hi):
        raise ModelError(flag, text, f"a number in [{lo:g}, {hi:g}]")
    return val


def field_flag(flag: str, text: str | None, attr: str, sc):
    """A scenario field given on the command line: the range is the field's own
    (:data:`~ebvs_hybrid.scenario.fields.FIELD`), evaluated on the scenario it changes; an
    error names the flag."""
    if text is None:
        return None
    spec = FIELD[attr]
    try:
        return spec.check(float(text), sc)
    except (ValueError, OverflowError):  # ModelError is a ValueError
        raise ModelError(flag, text, spec.allowed(sc)) from None


def add_uncertainty_arguments(p):
    """Noise, calibration-error and switching flags (see :mod:`ebvs_hybrid.servo.uncertainty`)."""
    g = p.add_argument_group("noise and calibration errors of the controller")
    g.add_argument("--pixel-noise", default=None, metavar="SIGMA", help="feature noise per processed image (px)")
    g.add_argument("--noise-seed", default=None, metavar="N", help="seed of the pixel noise")
    g.add_argument("--focal-error", default=None, metavar="REL", help="relative error of the controller's focal length")
    g.add_argument("--depth-error", default=None, metavar="REL", help="relative error of the controller's depths")
    g.add_argument("--emc-translation-error", default=None, metavar="X,Y,Z", help="hand-eye translation error (m)")
    g.add_argument("--emc-rotation-error", default=None, metavar="R,P,Y", help="hand-eye rotation error (deg)")
    g.add_argument("--smooth-mu", default=None, metavar="MU", help="remove the velocity jump at OFF->ON with exp(-MU t) (1/s)")


def _triple(flag: str, text: str | None, lim: float):
    if text is None:
        return None
    parts = text.split(",")
    vals = [parse_number(flag, p, -lim, lim) for p in parts] if len(parts) == 3 else None
    if vals is None:
        raise ModelError(flag, text, f"three comma-separated numbers in [{-lim:g}, {lim:g}]")
    return tuple(vals)


def scenario_from_args(a):
    """The scenario named on the command line with the hybrid overrides applied (each value
    is validated again by the scenario itself)."""
    from ebvs_hybrid.scenario.definition import load_scenario

    sc = load_scenario(a.scenario)
    changes = {}
    for flag, attr in (("--min-dwell", "min_dwell"), ("--hysteresis", "hysteresis_px"), ("--smooth-mu", "smooth_mu")):
        val = field_flag(flag, getattr(a, flag[2:].replace("-", "_"), None), attr, sc)
        if val is not None:
            changes[attr] = val
    for key in ("hold_frame", "prediction_path"):
        if getattr(a, key, None) is not None:
            changes[key] = getattr(a, key)
    unc = {}
    for flag, key, lo, hi in (("--pixel-noise", "pixel_noise_px", 0.0, 50.0), ("--focal-error", "focal_error", -0.49, 0.49),
                              ("--depth-error", "depth_error", -0.89, 8.9)):
        val = parse_number(flag, getattr(a, flag[2:].replace("-", "_"), None), lo, hi)
        if val is not None:
            unc[key] = val
    seed = parse_number("--noise-seed", getattr(a, "noise_seed", None), 0, 2**62)
    if seed is not None:
        if seed != int(seed):
            raise ModelError("--noise-seed", a.noise_seed, "a whole number >= 0")
        unc["noise_seed"] = int(seed)
    for flag, key, lim in (("--emc-translation-error", "emc_translation_error_m", 0.5), ("--emc-rotation-error", "emc_rpy_error_deg", 45.0)):
        val = _triple(flag, getattr(a, flag[2:].replace("-", "_"), None), lim)
        if val is not None:
            unc[key] = val
    if unc:
        import dataclasses

        changes["uncertainty"] = dataclasses.replace(sc.uncertainty, **unc)
    return sc.replace(**changes) if changes else sc


BACKEND_CHOICES = ("auto", "compiled", "vm", "reference")
BACKEND_HELP = ("what computes the numbers: auto (default: the fastest that covers the run), compiled, reference; "
                "vm (the sampled engine's compiled kernel run by numpy)")


def cmd_simulate(a):
    from ebvs_hybrid.engines.api import simulate

    out = _out_dir(a.out)
    sc = scenario_from_args(a)
    r = simulate(sc, strategy=a.strategy, engine=a.engine, backend=a.backend)
    m = r.metrics
    if out is not None:
        write_atomic(out / "metrics.json", dumps(m) + "\n")
        write_atomic(out / "trajectory.csv", trajectory_csv(r))
        write_atomic(out / "crossings.csv", crossings_csv(r))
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
        for value in extra.values():
            print(dumps(value))
    return 0


TABLE_COLUMNS = [
    ("scenario", "scenario", "{}"), ("strategy", "strategy", "{}"), ("engine", "engine", "{}"),
    ("outcome", "outcome", "{}"), ("n_events", "events", "{}"), ("off_intervals", "OFF", "{}"),
    ("mode_switches", "switches", "{}"), ("images_processed", "images", "{}"), ("frames", "frames", "{}"),
    ("t_final", "t_final[s]", "{:.2f}"), ("final_error_px", "err[px]", "{:.3f}"),
    ("min_border_margin_px", "margin[px]", "{:.1f}"),
]


def format_table(rows) -> str:
    cells = [[h for _, h, _ in TABLE_COLUMNS]]
    for m in rows:
        cells.append([fmt.format(m[k]) if m[k] is not None else "-" for k, _, fmt in TABLE_COLUMNS])
    widths = [max(len(r[i]) for r in cells) for i in range(len(TABLE_COLUMNS))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in cells)


def _progress(a) -> bool:
    """A progress bar on stderr: when it is a terminal (as sweeps do) and not ``--quiet``."""
    return not a.quiet and bool(getattr(sys.stderr, "isatty", lambda: False)())


def cmd_demo(a):
    """Both paper scenarios × every strategy × both engines as a table, then the report."""
    from tqdm import tqdm

    from ebvs_hybrid.engines.api import simulate
    from ebvs_hybrid.report.reproduce import reproduce

    runs = [(name, engine, strategy.value) for name in ("paper-5.1", "paper-5.2") for engine in ("continuous", "sampled")
            for strategy in Strategy]
    rows = []
    with tqdm(runs, desc="demo: the paper scenarios", unit="run", disable=not _progress(a), file=sys.stderr, leave=False) as bar:
        for name, engine, strategy in bar:
            rows.append(simulate(name, strategy=strategy, engine=engine).metrics)
    print(format_table(rows), flush=True)
    print(f"report: {reproduce(Path('out/reproduce'), progress=_progress(a))}")
    return 0


def cmd_reproduce(a):
    """Both paper experiments × all strategies: PNG figures and a self-contained report.html."""
    from ebvs_hybrid.report.reproduce import reproduce

    out = _out_dir(a.out)
    print(reproduce(out, engine=a.engine, progress=_progress(a)))
    return 0


def _int_arg(field, text, lo, hi=None):
    allowed = f"an integer >= {lo}" if hi is None else f"an integer in {lo}..{hi}"
    try:
        v = int(str(text), 10)
    except ValueError:
        raise ModelError(field, text, allowed) from None
    if v < lo or (hi is not None and v > hi):
        raise ModelError(field, text, allowed)
    return v


def cmd_sweep(a):
    """``ebvs sweep``: Monte Carlo over perturbed starts (see :mod:`ebvs_hybrid.analysis.sweep`)."""
    import time

    from ebvs_hybrid.analysis.perturbation import _check_scale
    from ebvs_hybrid.scenario.definition import load_scenario
    from ebvs_hybrid.analysis.sweep import DaskExecutor, LocalExecutor, _check_out, _scenario_key, parse_strategies, sweep

    n = _int_arg("--n", a.n, 1)
    seed = _int_arg("--seed", a.seed, 0)
    strategies = parse_strategies(a.strategies)
    try:
        scale = _check_scale(a.scale)
    except ModelError:
        raise ModelError("--scale", a.scale, "a finite number >= 0") from None
    try:
        _check_out(a.out)
    except ModelError as exc:
        raise ModelError("--out", a.out, exc.allowed) from None
    sc = load_scenario(a.scenario)
    key = _scenario_key(a.scenario)
    if a.scheduler is not None and a.workers is not None:
        raise ModelError("--workers", a.workers, "nothing when --scheduler is given (the cluster has its workers)")
    if a.scheduler is not None:
        try:
            executor = DaskExecutor(a.scheduler)
        except ModelError as exc:
            raise ModelError("--scheduler", a.scheduler, exc.allowed) from None
    else:
        # at most 256 local processes: --workers 100000 must not fork a process per run
        executor = LocalExecutor(None if a.workers is None else _int_arg("--workers", a.workers, 1, 256))
    t0 = time.perf_counter()
    try:
        rows = sweep(key, n, seed, strategies, a.out, executor, scale=scale, engine=a.engine, resume=a.resume,
                     backend=a.backend, specs=a.specs)
    finally:
        executor.close()
    dt = time.perf_counter() - t0
    invalid = len({r["run"] for r in rows if r["outcome"] == "invalid_start"})
    parts = []
    for st in strategies:
        valid = [r for r in rows if r["strategy"] == st and r["outcome"] != "invalid_start"]
        k = sum(1 for r in valid if r["converged"])
        parts.append(f"{st} {k}/{len(valid)}" + (f" ({k / len(valid):.1%})" if valid else ""))
    print(f"{sc.name}: {n} runs x {len(strategies)} strategies, {invalid} invalid start(s); "
          f"success {', '.join(parts)}; wrote {a.out} in {dt:.1f} s")
    return 0


def cmd_report(a):
    """``ebvs report``: HTML report of a sweep file (see :mod:`ebvs_hybrid.report.study`)."""
    from ebvs_hybrid.report.study import write_report

    out = write_report(a.results, a.out, progress=_progress(a))
    print(f"wrote {out}")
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


def _strategy_help() -> str:
    from ebvs_hybrid.hybrid.strategies import plugins

    return "; ".join(f"{p.name}: {p.help}" for p in plugins()) + ". Default: the scenario's own"


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="ebvs", description="Event-based visual servoing with features' prediction as a hybrid automaton.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    s = sub.add_parser("scenarios", help="list the built-in scenarios")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_scenarios)
    s = sub.add_parser("scenario", help="scenario files")
    ss = s.add_subparsers(dest="action", required=True, parser_class=_Parser)
    e = ss.add_parser("export", help="print a built-in scenario as self-contained TOML")
    e.add_argument("name")
    e.set_defaults(func=cmd_scenario_export)
    s = sub.add_parser("simulate", help="run one scenario")
    s.add_argument("scenario", help="a built-in name or a .toml file")
    s.add_argument("--strategy", default=None, choices=[x.value for x in Strategy], help=_strategy_help())
    s.add_argument("--engine", default="continuous", choices=[x.value for x in Engine], help="default: continuous (the hybrid arc)")
    s.add_argument("--backend", default="auto", choices=BACKEND_CHOICES, help=BACKEND_HELP)
    s.add_argument("--min-dwell", type=str, default=None, metavar="S", help="least time between mode switches (s); default one frame")
    s.add_argument("--hysteresis", type=str, default=None, metavar="PX", help="width of the guards' hysteresis (px); default 0")
    s.add_argument("--hold-frame", default=None, choices=[x.value for x in HoldFrame],
                   help="what OFF_HOLD keeps: the camera twist or the flange's base-frame twist; default: the scenario's")
    s.add_argument("--prediction-path", default=None, choices=[x.value for x in PredictionPath],
                   help="the blind path: eq. (7)-(8) as written (seed) or the camera centre on a line; default: the scenario's")
    add_uncertainty_arguments(s)
    s.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    s.add_argument("--diagnostics", action="store_true",
                   help="with --json, add a 'diagnostics' object (prediction error, blind-path chord deviation, predict-fov margins)")
    s.add_argument("--certificates", action="store_true",
                   help="add a 'certificates' object: frame steps vs the band, the hysteresis dwell bound, V = |s - s*|^2 in ON")
    s.add_argument("--out", help="write metrics.json, trajectory.csv and crossings.csv here")
    s.set_defaults(func=cmd_simulate)
    from ebvs_hybrid.cli.specs import add_commands

    add_commands(sub, _strategy_help())
    s = sub.add_parser("linear", help="the ON loop linearised at s*: poles and decay rate against a simulation")
    s.add_argument("scenario", help="a built-in name or a .toml file")
    s.add_argument("--engine", default="continuous", choices=[x.value for x in Engine], help="default: continuous (the hybrid arc)")
    s.add_argument("--strategy", default=None, choices=[x.value for x in Strategy], help=_strategy_help())
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_linear)
    s = sub.add_parser("demo", help="both paper scenarios, all strategies, both engines")
    s.add_argument("--quiet", action="store_true", help="no progress bar (shown on stderr when it is a terminal)")
    s.set_defaults(func=cmd_demo)
    s = sub.add_parser("reproduce", help="the seed's Fig. 6-11 for both paper experiments as PNGs and report.html")
    s.add_argument("--out", default="out/reproduce", help="directory for the PNGs and report.html (default out/reproduce)")
    s.add_argument("--engine", default="continuous", choices=[x.value for x in Engine], help="default: continuous (the hybrid arc)")
    s.add_argument("--quiet", action="store_true", help="no progress bar (shown on stderr when it is a terminal)")
    s.set_defaults(func=cmd_reproduce)
    s = sub.add_parser("sweep", help="Monte Carlo sweep over perturbed initial joints (CSV or Parquet)")
    s.add_argument("scenario", help="a built-in name or a .toml file")
    s.add_argument("--n", required=True, help="number of perturbed starts (>= 1)")
    s.add_argument("--seed", default="0", help="random seed (>= 0); run i depends only on (seed, i)")
    s.add_argument("--strategies", default="ibvs,hold,predict",
                   help="comma-separated, of " + ", ".join(x.value for x in Strategy) + " (default ibvs,hold,predict)")
    s.add_argument("--out", required=True, help="output file, .csv or .parquet")
    s.add_argument("--scale", default="1.0", help="multiplies the scenario's joint_sigma_deg (default 1)")
    s.add_argument("--engine", default="sampled", choices=[x.value for x in Engine], help="default: sampled (the frame loop)")
    s.add_argument("--backend", default="auto", choices=BACKEND_CHOICES, help=BACKEND_HELP)
    s.add_argument("--workers", default=None, help="local worker processes (default: all cores; 1: in-process)")
    s.add_argument("--scheduler", default=None, help="a dask.distributed scheduler address, e.g. tcp://host:8786")
    s.add_argument("--specs", action="store_true",
                   help="fill the robustness_<spec> columns (rtamt on every run's arc; tens of times slower on the sampled engine)")
    s.add_argument("--resume", action="store_true",
                   help="continue a killed sweep: keep the rows already in --out (or its .partial.csv), run the rest")
    s.set_defaults(func=cmd_sweep)
    s = sub.add_parser("report", help="HTML convergence / events / visibility report of a sweep file")
    s.add_argument("results", help="a sweep file (.csv or .parquet)")
    s.add_argument("--out", required=True, help="the HTML file to write")
    s.add_argument("--quiet", action="store_true", help="no progress bar (shown on stderr when it is a terminal)")
    s.set_defaults(func=cmd_report)
    return p


def _error(message) -> int:
    """Bad input: one line on stderr (line breaks and lone surrogates escaped), status 2."""
    from ebvs_hybrid.errors import _one_line

    print(f"ebvs: error: {_one_line(message)}", file=sys.stderr)
    return 2


def _check_argv(argv):
    """Arguments given in-process must be strings without NUL (a real command line cannot
    hold one; a path with one would make the file system calls raise)."""
    for arg in argv:
        if not isinstance(arg, str) or "\x00" in arg:
            raise ModelError("argument", arg, "a string without NUL characters")


def main(argv=None) -> int:
    try:
        if argv is not None:
            _check_argv(argv)
        a = build_parser().parse_args(argv)
        return a.func(a)
    except EbvsError as exc:
        return _error(exc)
    except KeyboardInterrupt:
        print("ebvs: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except OSError as exc:  # an output path that cannot be written (permission, not a directory...)
        where = exc.filename if exc.filename is not None else "output"
        return _error(f"{where}: got {exc.strerror or type(exc).__name__}; allowed: a path that can be written")
    except SystemExit as exc:  # argparse's --help (errors are raised as EbvsError above)
        return 0 if exc.code in (None, 0) else 2


if __name__ == "__main__":
    sys.exit(main())
