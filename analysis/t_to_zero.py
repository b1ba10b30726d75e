"""The sampled engine tends to the continuous arc as ``T → 0`` (issue "Engines you can trust").

For each paper scenario × strategy, ``--n`` seeded random starts (the sweeps' perturbation,
invalid starts skipped) are run on the certified continuous engine and on the frame loop at
``T, T/2, ..., T/32`` (``T`` the scenario's own period), with ``k = λ/T`` fixed
(:meth:`Scenario.with_frame_period`) and the hybrid model fixed in seconds (the dwell and the
first-image lock, ``hybrid.min_dwell_s``). Two arcs *agree* when their outcomes and event
sequences (feature, region, direction) are equal; for agreeing pairs the event-time gap is
the largest ``|t_sampled - t_continuous|`` over the events. The frame loop detects a crossing
at the first frame after it and holds each joint rate for a frame, so the gap should shrink
in proportion to ``T``: the ``gap/T`` column stays bounded.

    .venv/bin/python analysis/t_to_zero.py --n 40 --json t_to_zero.json

prints a Markdown table (the one in docs/engines.md) and, with ``--json``, writes the rows.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from multiprocessing import Pool

import numpy as np

import ebvs_hybrid
from ebvs_hybrid.errors import EbvsError
from ebvs_hybrid.scenario.perturbation import draw_perturbations

SCENARIOS = ("paper-5.1", "paper-5.2")
STRATEGIES = ("ibvs", "hold", "predict")
DIVISORS = (1, 2, 4, 8, 16, 32)  # 1: the scenario's own 25 frames/s


def starts(name: str, n: int, seed: int) -> list[np.ndarray]:
    """The first ``n`` valid perturbed starts of the sweep draws (seed, i = 0, 1, ...)."""
    sc = ebvs_hybrid.load_scenario(name)
    out, i = [], 0
    draws = draw_perturbations(sc, 20 * n, seed)
    while len(out) < n and i < len(draws):
        with contextlib.suppress(EbvsError):  # a start the scenario refuses: the next draw
            out.append(sc.replace(q0=sc.q0 + np.radians(draws[i])).q0)
        i += 1
    return out


def arc_summary(r) -> dict:
    return {
        "outcome": r.outcome,
        "events": [(c.feature, c.region, c.direction) for c in r.events],
        "t": [c.t for c in r.events],
    }


def compare(task) -> dict:
    name, strategy, q0 = task
    sc = ebvs_hybrid.load_scenario(name).replace(q0=q0)
    ref = arc_summary(ebvs_hybrid.simulate(sc, strategy=strategy, engine="continuous"))
    row = {"scenario": name, "strategy": strategy}
    for div in DIVISORS:
        s = arc_summary(
            ebvs_hybrid.simulate(sc.with_frame_period(sc.frame_period / div), strategy=strategy, engine="sampled")
        )
        agree = s["outcome"] == ref["outcome"] and s["events"] == ref["events"]
        gap = max((abs(a - b) for a, b in zip(s["t"], ref["t"])), default=0.0) if agree else None
        row[f"T/{div}"] = {"agree": agree, "gap": gap}
    return row


def table(rows: list[dict], T: float) -> str:
    lines = [
        "| scenario | strategy | " + " | ".join(f"T/{d}: agree, max gap (gap/T)" for d in DIVISORS) + " |",
        "|---|---|" + "---|" * len(DIVISORS),
    ]
    for name in SCENARIOS:
        for strategy in STRATEGIES:
            rs = [r for r in rows if r["scenario"] == name and r["strategy"] == strategy]
            if not rs:
                continue
            cells = []
            for d in DIVISORS:
                ok = [r[f"T/{d}"] for r in rs if r[f"T/{d}"]["agree"]]
                gap = max((c["gap"] for c in ok), default=0.0)
                cells.append(f"{len(ok)}/{len(rs)}, {gap * 1e3:.1f} ms ({gap / (T / d):.2f})")
            lines.append(f"| {name} | {strategy} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=40, help="starts per scenario")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", help="write the rows here")
    a = ap.parse_args(argv)
    tasks = [(name, s, q0) for name in SCENARIOS for q0 in starts(name, a.n, a.seed) for s in STRATEGIES]
    with Pool(a.workers) as pool:
        rows = pool.map(compare, tasks, chunksize=4)
    print(table(rows, ebvs_hybrid.load_scenario(SCENARIOS[0]).frame_period))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
