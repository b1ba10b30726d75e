"""The tables of the paper scenarios in docs/results.md, as the code runs them: every engine
and frame rate (the built-in scenarios, the PA-10's speed limits on), and the ideal arm beside
the limited one.

    .venv/bin/python analysis/paper_table.py            # the first table
    .venv/bin/python analysis/paper_table.py --limits   # ideal vs limited

print the Markdown tables; ``tests/test_paper_scenarios.py`` checks that docs/results.md holds
exactly this text.
"""

from __future__ import annotations

import sys

import ebvs_hybrid

ROWS = (("paper-5.1", ("ibvs", "hold", "predict")), ("paper-5.2", ("ibvs", "hold", "predict")))
RUNS = (
    ("continuous", "continuous", None),
    ("sampled, 25 frames/s", "sampled", None),
    ("sampled, 100 frames/s", "sampled", 0.01),
)


def _events(m) -> str:
    return ", ".join(f"{e['feature']}{'↑' if e['direction'] == 'in' else '↓'}{e['region'][0]}" for e in m["events"])


def paper_table(results=None) -> str:
    """``results``: optional ``{(scenario, strategy, engine): SimulationResult}`` of the
    scenario's own frame rate, reused instead of running again."""
    lines = [
        "| scenario | strategy | engine | outcome | events | OFF | images | t_final [s] | event sequence |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, strategies in ROWS:
        sc = ebvs_hybrid.load_scenario(name)
        for strategy in strategies:
            for label, engine, T in RUNS:
                r = (results or {}).get((name, strategy, engine)) if T is None else None
                if r is None:
                    r = ebvs_hybrid.simulate(
                        sc if T is None else sc.with_frame_period(T), strategy=strategy, engine=engine
                    )
                m = r.metrics
                lines.append(
                    f"| {name} | {strategy} | {label} | {m['outcome']} | {m['n_events']} | {m['off_intervals']} | "
                    f"{m['images_processed']} | {m['t_final']:.2f} | {_events(m)} |"
                )
    return "\n".join(lines)


def limits_table(results=None) -> str:
    """The paper runs on both engines with the ideal arm (``limits = false``) and with the
    PA-10's speed limits (the built-in scenarios): events, OFF intervals, time to converge,
    the largest commanded ``|q̇ᵢ|/q̇ᵢmax`` and the time the command was saturated.
    ``results`` as in :func:`paper_table` (the limited runs)."""
    lines = [
        "| scenario | strategy | engine | arm | outcome | events | OFF | t_final [s] | max q̇/q̇max | saturated [s] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, strategies in ROWS:
        sc = ebvs_hybrid.load_scenario(name)
        for strategy in strategies:
            for engine in ("continuous", "sampled"):
                for arm, limits in (("ideal", False), ("limited", True)):
                    r = (results or {}).get((name, strategy, engine)) if limits else None
                    if r is None:
                        r = ebvs_hybrid.simulate(sc.replace(limits=limits), strategy=strategy, engine=engine)
                    m = r.metrics
                    lines.append(
                        f"| {name} | {strategy} | {engine} | {arm} | {m['outcome']} | {m['n_events']} | "
                        f"{m['off_intervals']} | {m['t_final']:.2f} | {m['max_joint_rate_ratio']:.2f} | "
                        f"{m['saturated_time_s']:.2f} |"
                    )
    return "\n".join(lines)


if __name__ == "__main__":
    print(limits_table() if "--limits" in sys.argv[1:] else paper_table())
    sys.exit(0)
