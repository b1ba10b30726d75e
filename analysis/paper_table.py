"""The table of the paper scenarios in docs/results.md: every engine and frame rate, as the code runs it.

    .venv/bin/python analysis/paper_table.py

prints the Markdown table; ``tests/test_paper_scenarios.py`` checks that docs/results.md holds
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


if __name__ == "__main__":
    print(paper_table())
    sys.exit(0)
