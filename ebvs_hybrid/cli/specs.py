"""The ``ebvs check`` and ``ebvs falsify`` commands (specifications, :mod:`ebvs_hybrid.analysis.specs`;
falsification, :mod:`ebvs_hybrid.analysis.falsify`).

::

    ebvs check SCENARIO|FILE [--strategy S] [--engine E] [--spec NAME|FORMULA ...] [--json]
    ebvs falsify SCENARIO|FILE [--strategy S] --spec NAME|FORMULA --budget N --seed K --out worst.toml
                 [--engine E] [--box-sigmas K] [--uncertainty-box] [--method cma|de|random] [--json]
"""

from __future__ import annotations

from pathlib import Path

from ebvs_hybrid.engines import Engine
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.hybrid.automaton import Strategy

__all__ = ["add_commands"]


def cmd_check(a):
    from ebvs_hybrid.analysis.specs import check
    from ebvs_hybrid.cli.output import dumps
    from ebvs_hybrid.engines.api import simulate
    from ebvs_hybrid.scenario.definition import load_scenario
    from ebvs_hybrid.scenario.spec_grammar import resolve_specs

    sc = load_scenario(a.scenario)
    specs = resolve_specs(sc, a.spec, "--spec")
    r = simulate(sc, strategy=a.strategy, engine=a.engine)
    rows = check(r, sc, specs)
    if a.json:
        print(dumps(rows))
    else:
        width = max(len(x["name"]) for x in rows)
        for x in rows:
            verdict = "satisfied" if x["satisfied"] else "VIOLATED"
            print(f"{x['name']:<{width}}  {x['robustness']:>12.6g}  {verdict:<9}  {x['formula']}")
    return 0


def _int(flag, text, lo):
    from ebvs_hybrid.cli.args import int_arg

    return int_arg(flag, text, lo)


def cmd_falsify(a):
    from ebvs_hybrid.analysis.falsify import falsify, worst_scenario
    from ebvs_hybrid.cli.args import parse_number, progress
    from ebvs_hybrid.cli.output import dumps
    from ebvs_hybrid.files import write_atomic
    from ebvs_hybrid.scenario.definition import load_scenario, scenario_to_toml
    from ebvs_hybrid.scenario.spec_grammar import resolve_specs

    budget = _int("--budget", a.budget, 1)
    seed = _int("--seed", a.seed, 0)
    k = parse_number("--box-sigmas", a.box_sigmas, 1e-6, 100.0)
    out = Path(a.out)
    if out.suffix != ".toml" or (out.exists() and out.is_dir()):
        raise ModelError("--out", a.out, "a .toml file to write the worst start to")
    sc = load_scenario(a.scenario)
    spec = resolve_specs(sc, [a.spec], "--spec")[0]
    f = falsify(
        sc,
        a.strategy,
        spec,
        budget,
        seed,
        engine=a.engine,
        box_sigmas=k,
        uncertainty=a.uncertainty_box,
        method=a.method,
        progress=progress(a),
    )
    write_atomic(out, scenario_to_toml(worst_scenario(f)))
    d = {**f.as_dict(), "out": str(out)}
    if a.json:
        print(dumps(d))
    else:
        q = ", ".join(f"{x:.4f}" for x in d["q0_deg"])
        print(
            f"{f.spec.name} with {f.strategy} ({f.engine}, {f.method}): robustness {f.robustness:.6g} "
            f"after {f.evaluations} runs at q0 = [{q}] deg; wrote {out}"
        )
    return 0


def add_commands(sub, strategy_help: str):
    """Add ``check`` and ``falsify`` to the ``ebvs`` sub-parsers ``sub``."""
    from ebvs_hybrid.cli.args import SCENARIO_ENGINE_HELP, add_quiet

    strategies = [x.value for x in Strategy]
    engines = [x.value for x in Engine]
    s = sub.add_parser("check", help="STL robustness of a run for the built-in and the scenario's specs (rtamt)")
    s.add_argument("scenario", help="a built-in name or a .toml file")
    s.add_argument("--strategy", default=None, choices=strategies, help=strategy_help)
    s.add_argument("--engine", default=None, choices=engines, help=SCENARIO_ENGINE_HELP)
    s.add_argument(
        "--spec",
        action="append",
        default=None,
        metavar="NAME|FORMULA",
        help="a spec name (visible, converges, off_bounded, in_front or the scenario's) or an STL formula "
        "over the signals of ebvs_hybrid.analysis.specs; repeat for several; default: all",
    )
    s.add_argument("--json", action="store_true", help="print a list of {name, formula, robustness, satisfied}")
    s.set_defaults(func=cmd_check)
    s = sub.add_parser("falsify", help="search the start box for the least robust run of a spec")
    s.add_argument("scenario", help="a built-in name or a .toml file")
    s.add_argument("--strategy", default=None, choices=strategies, help=strategy_help)
    s.add_argument("--spec", required=True, metavar="NAME|FORMULA", help="the spec to falsify (a name or a formula)")
    s.add_argument("--budget", required=True, help="the number of runs (>= 1)")
    s.add_argument("--seed", default="0", help="the optimiser's seed (>= 0)")
    s.add_argument("--out", required=True, help="the .toml file to write the worst start to")
    s.add_argument("--engine", default="sampled", choices=engines, help="default: sampled (the batch path)")
    s.add_argument("--box-sigmas", default="3", metavar="K", help="joint offsets within ±K·joint_sigma_deg (default 3)")
    s.add_argument(
        "--uncertainty-box",
        action="store_true",
        help="search the controller's focal error (±0.05) and depth error (±0.2) too",
    )
    s.add_argument(
        "--method",
        default="cma",
        choices=["cma", "de", "random"],
        help="cma: CMA-ES (default); de: differential evolution; random: uniform sampling (the baseline)",
    )
    s.add_argument("--json", action="store_true", help="print {robustness, q0_deg, evaluations, ...}")
    add_quiet(s)
    s.set_defaults(func=cmd_falsify)
