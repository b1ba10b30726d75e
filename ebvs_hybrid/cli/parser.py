"""The ``ebvs`` argument parser: one small function per sub-command, each naming its defaults."""

from __future__ import annotations

import argparse

from ebvs_hybrid.cli import commands
from ebvs_hybrid.cli.args import (
    BACKEND_CHOICES,
    BACKEND_HELP,
    SCENARIO_ENGINE_HELP,
    Parser,
    add_actuator_arguments,
    add_quiet,
    add_trigger_arguments,
    add_uncertainty_arguments,
    strategy_help,
)
from ebvs_hybrid.cli.basin import add_basin
from ebvs_hybrid.cli.dataload_cmd import add_dataload
from ebvs_hybrid.cli.specs import add_commands
from ebvs_hybrid.engines import Engine
from ebvs_hybrid.hybrid.automaton import Strategy
from ebvs_hybrid.model.sensor import Sensor
from ebvs_hybrid.servo.control import HoldFrame
from ebvs_hybrid.servo.prediction import PredictionPath


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="ebvs", description="Event-based visual servoing with features' prediction as a hybrid automaton.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
    _add_scenarios(sub)
    _add_scenario(sub)
    _add_simulate(sub)
    add_commands(sub, strategy_help())
    add_dataload(sub)
    _add_linear(sub)
    _add_demo(sub)
    _add_reproduce(sub)
    _add_sweep(sub)
    add_basin(sub)
    _add_report(sub)
    _add_compare(sub)
    return p


def _add_scenarios(sub) -> None:
    s = sub.add_parser("scenarios", help="list the built-in scenarios")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=commands.cmd_scenarios)


def _add_scenario(sub) -> None:
    s = sub.add_parser("scenario", help="scenario files")
    ss = s.add_subparsers(dest="action", required=True, parser_class=Parser)
    e = ss.add_parser("export", help="print a built-in scenario as self-contained TOML")
    e.add_argument("name")
    e.set_defaults(func=commands.cmd_scenario_export)


def _add_simulate(sub) -> None:
    s = sub.add_parser("simulate", help="run one scenario")
    s.add_argument("scenario", help="a built-in name or a .toml file")
    s.add_argument("--strategy", default=None, choices=[x.value for x in Strategy], help=strategy_help())
    s.add_argument("--engine", default=None, choices=[x.value for x in Engine], help=SCENARIO_ENGINE_HELP)
    s.add_argument("--backend", default="auto", choices=BACKEND_CHOICES, help=BACKEND_HELP)
    s.add_argument(
        "--min-dwell",
        type=str,
        default=None,
        metavar="S",
        help="least time between mode switches (s); default one frame",
    )
    s.add_argument(
        "--hysteresis", type=str, default=None, metavar="PX", help="width of the guards' hysteresis (px); default 0"
    )
    s.add_argument(
        "--hold-frame",
        default=None,
        choices=[x.value for x in HoldFrame],
        help="what OFF_HOLD keeps: the camera twist or the flange's base-frame twist; default: the scenario's",
    )
    s.add_argument(
        "--prediction-path",
        default=None,
        choices=[x.value for x in PredictionPath],
        help="the blind path: eq. (7)-(8) as written (seed) or the camera centre on a line; default: the scenario's",
    )
    s.add_argument(
        "--sensor",
        default=None,
        choices=[x.value for x in Sensor],
        help="frame, or event-camera (the [sensor] table: emulated on the sampled engine, the ideal sensor's wake guard on the continuous one): default the scenario's",
    )
    add_uncertainty_arguments(s)
    add_trigger_arguments(s)
    add_actuator_arguments(s)
    s.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    s.add_argument(
        "--diagnostics",
        action="store_true",
        help="with --json, add a 'diagnostics' object (prediction error, blind-path chord deviation, predict-fov margins)",
    )
    s.add_argument(
        "--certificates",
        action="store_true",
        help="add a 'certificates' object: frame steps vs the band, the hysteresis dwell bound, V = |s - s*|^2 in ON",
    )
    s.add_argument(
        "--out",
        help="write metrics.json, trajectory.csv and crossings.csv here (and events.aedat4 with an event camera)",
    )
    s.set_defaults(func=commands.cmd_simulate)


def _add_linear(sub) -> None:
    s = sub.add_parser("linear", help="the ON loop linearised at s*: poles and decay rate against a simulation")
    s.add_argument("scenario", help="a built-in name or a .toml file")
    s.add_argument(
        "--engine", default="continuous", choices=[x.value for x in Engine], help="default: continuous (the hybrid arc)"
    )
    s.add_argument("--strategy", default=None, choices=[x.value for x in Strategy], help=strategy_help())
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=commands.cmd_linear)


def _add_demo(sub) -> None:
    s = sub.add_parser("demo", help="both paper scenarios, all strategies, both engines")
    add_quiet(s)
    s.set_defaults(func=commands.cmd_demo)


def _add_reproduce(sub) -> None:
    s = sub.add_parser("reproduce", help="the seed's Fig. 6-11 for both paper experiments as PNGs and report.html")
    s.add_argument(
        "--out", default="out/reproduce", help="directory for the PNGs and report.html (default out/reproduce)"
    )
    s.add_argument(
        "--engine", default="continuous", choices=[x.value for x in Engine], help="default: continuous (the hybrid arc)"
    )
    add_quiet(s)
    s.set_defaults(func=commands.cmd_reproduce)


def _add_sweep(sub) -> None:
    s = sub.add_parser("sweep", help="Monte Carlo sweep over perturbed initial joints (CSV or Parquet)")
    s.add_argument("scenario", help="a built-in name or a .toml file")
    s.add_argument("--n", required=True, help="number of perturbed starts (>= 1)")
    s.add_argument("--seed", default="0", help="random seed (>= 0); run i depends only on (seed, i)")
    s.add_argument(
        "--strategies",
        default="ibvs,hold,predict",
        help="comma-separated, of " + ", ".join(x.value for x in Strategy) + " (default ibvs,hold,predict)",
    )
    s.add_argument("--out", required=True, help="output file, .csv or .parquet")
    s.add_argument("--scale", default="1.0", help="multiplies the scenario's joint_sigma_deg (default 1)")
    s.add_argument(
        "--engine", default="sampled", choices=[x.value for x in Engine], help="default: sampled (the frame loop)"
    )
    s.add_argument("--backend", default="auto", choices=BACKEND_CHOICES, help=BACKEND_HELP)
    add_executor_arguments(s)
    s.add_argument(
        "--specs",
        action="store_true",
        help="fill the robustness_<spec> columns (rtamt on every run's arc; tens of times slower on the sampled engine)",
    )
    s.add_argument(
        "--resume",
        action="store_true",
        help="continue a killed sweep: keep the rows in its journal <out>.partial.csv (or a finished --out), "
        "run the rest; refused if they are another sweep's",
    )
    add_quiet(s)
    s.set_defaults(func=commands.cmd_sweep)


def add_executor_arguments(s) -> None:
    """``--workers`` and ``--scheduler``: where the runs go (``ebvs sweep``, ``ebvs compare``)."""
    s.add_argument(
        "--workers",
        default=None,
        help="local worker processes (default and at most: the cores, as memory allows; 1: in-process)",
    )
    s.add_argument("--scheduler", default=None, help="a dask.distributed scheduler address, e.g. tcp://host:8786")


def _add_report(sub) -> None:
    s = sub.add_parser("report", help="HTML convergence / events / visibility report of a sweep file")
    s.add_argument("results", help="a sweep file (.csv or .parquet)")
    s.add_argument("--out", required=True, help="the HTML file to write")
    add_quiet(s)
    s.set_defaults(func=commands.cmd_report)


def _add_compare(sub) -> None:
    s = sub.add_parser(
        "compare",
        help="the region and trigger rules against periodic IBVS at the same image budget (compare.csv, compare.html)",
    )
    s.add_argument("scenario", help="a built-in name or a .toml file")
    s.add_argument("--n", required=True, help="number of perturbed starts (>= 1)")
    s.add_argument("--seed", default="0", help="random seed (>= 0)")
    s.add_argument("--out", required=True, help="directory for compare.csv and compare.html")
    s.add_argument("--sigmas", default="0.2,0.5,0.8", help="threshold rule's sigmas (default 0.2,0.5,0.8)")
    s.add_argument("--self-sigmas", default="0.5,0.9", help="self-triggered rule's sigmas (default 0.5,0.9)")
    s.add_argument(
        "--delays",
        default="0,0.04,0.08,0.12,0.2,0.3,0.4,0.6,0.8,1.0",
        help="delay sweep (s) for the max_delay_s column: the largest delay up to which at least 95 %% of the "
        "starts converge at every listed delay (empty: none)",
    )
    add_executor_arguments(s)
    add_quiet(s)
    s.set_defaults(func=commands.cmd_compare)
