"""The ``ebvs basin`` command: the basin map of a scenario (:mod:`ebvs_hybrid.analysis.basin`).

::

    ebvs basin SCENARIO|FILE [--joints I,J] [--range DEG] [--grid G] [--strategies S,...]
               [--engine sampled|continuous] [--metric outcome|time|events|margin] [--out DIR]

writes ``DIR/basin_<strategy>.png`` (one figure per strategy, :mod:`ebvs_hybrid.report.basin_map`)
and ``DIR/basin.csv``, all or nothing (:func:`~ebvs_hybrid.files.atomic_files`), and prints one line.
Joints are numbered from 1 (the PA-10's numbering). Bad input is one line naming the flag, exit 2.
"""

from __future__ import annotations

from ebvs_hybrid.errors import ModelError, printable

__all__ = ["add_basin", "cmd_basin"]


def _flag(flag: str, check, *args):
    """``check(*args)`` with its :class:`ModelError` naming the command's flag."""
    try:
        return check(*args)
    except ModelError as exc:
        raise ModelError(flag, exc.value, exc.allowed) from None


def cmd_basin(a):
    import time
    from pathlib import Path

    from ebvs_hybrid.analysis.basin import Metric, basin, basin_csv, check_grid, check_joints, check_range
    from ebvs_hybrid.analysis.sweep import parse_strategies
    from ebvs_hybrid.engines import Engine
    from ebvs_hybrid.files import atomic_files
    from ebvs_hybrid.report.basin_map import basin_pngs
    from ebvs_hybrid.scenario.definition import load_scenario

    sc = load_scenario(a.scenario)
    joints = _flag("--joints", check_joints, a.joints, sc.q0.shape[0])
    range_deg = _flag("--range", check_range, a.range)
    grid = _flag("--grid", check_grid, a.grid)
    strategies = _flag("--strategies", parse_strategies, a.strategies)
    if a.metric not in [m.value for m in Metric]:
        raise ModelError("--metric", a.metric, "one of " + ", ".join(m.value for m in Metric))
    if a.engine not in [e.value for e in Engine]:
        raise ModelError("--engine", a.engine, "one of " + ", ".join(e.value for e in Engine))
    out = Path(a.out if a.out is not None else f"basin_{sc.name}")
    if out.exists() and not out.is_dir():
        raise ModelError("--out", str(out), "a directory (it exists and is a file)")
    t0 = time.perf_counter()
    b = basin(a.scenario, joints, range_deg, grid, strategies, engine=a.engine, backend=a.backend)
    t_sim = time.perf_counter() - t0
    pngs = basin_pngs(b, a.metric)
    with atomic_files(out) as stage:
        for s, png in pngs.items():
            (stage / f"basin_{s}.png").write_bytes(png)
        (stage / "basin.csv").write_text(basin_csv(b), encoding="utf-8")
    parts = []
    for s in strategies:
        outcomes = b.values(s, Metric.OUTCOME)
        valid = int((outcomes != "invalid_start").sum())
        parts.append(f"{s} {int((outcomes == 'converged').sum())}/{valid}")
    print(
        f"{printable(sc.name)}: {grid}x{grid} starts over joints {joints[0]},{joints[1]} within ±{range_deg:g}°, "
        f"converged {', '.join(parts)} (valid starts); simulated in {t_sim:.1f} s, wrote {printable(str(out))} "
        f"in {time.perf_counter() - t0:.1f} s"
    )
    return 0


def add_basin(sub) -> None:
    from ebvs_hybrid.cli.args import BACKEND_CHOICES, BACKEND_HELP
    from ebvs_hybrid.hybrid.automaton import Strategy

    s = sub.add_parser("basin", help="the basin map: outcomes over a grid of offsets of two joints")
    s.add_argument("scenario", help="a built-in name or a .toml file")
    s.add_argument("--joints", default="2,4", help="the two joints I,J offset, numbered from 1 (default 2,4)")
    s.add_argument("--range", default="30", help="offsets within ±DEG degrees of the start (default 30)")
    s.add_argument("--grid", default="50", help="G: a G x G grid of starts (default 50)")
    s.add_argument(
        "--strategies",
        default="ibvs,hold,predict",
        help="comma-separated, of " + ", ".join(x.value for x in Strategy) + " (default ibvs,hold,predict)",
    )
    s.add_argument("--engine", default="sampled", help="sampled (default: one batch over the grid) or continuous")
    s.add_argument("--backend", default="auto", choices=BACKEND_CHOICES, help=BACKEND_HELP)
    s.add_argument(
        "--metric",
        default="outcome",
        help="what colours the cells: outcome (default), time (to converge), events, margin (smallest border margin)",
    )
    s.add_argument("--out", default=None, help="the directory of the figures and basin.csv (default basin_<scenario>)")
    s.set_defaults(func=cmd_basin)
