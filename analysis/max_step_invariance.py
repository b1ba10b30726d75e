"""Does the continuous engine's step bound change its results? It should change only the cost.

With the certified scan (``ebvs_hybrid/engines/guard_scan.py``) a crossing is found however
short the visit, so the step bound ``hybrid.max_step_s`` only decides how much work the
integrator does. This script runs every shipped scenario with ``ibvs``, ``hold`` and
``predict`` and a seeded set of perturbed starts (a sweep's draws, ``joint_sigma_deg``
about ``q0``, of ``paper-5.1`` with ``hold`` and ``paper-5.2`` with ``predict``) at
``max_step = T/2`` (the default) and ``T/50``, and compares

- the outcome,
- the crossing sequence (feature, region, direction, in order) and the events among them,
- the crossing times (reported: the largest difference).

Run (a few minutes on one core):

    .venv/bin/python analysis/max_step_invariance.py --n 100 --seed 2024
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import ebvs_hybrid
from ebvs_hybrid.scenario.perturbation import draw_perturbations

STRATEGIES = ("ibvs", "hold", "predict")


def signature(r):
    """What must not depend on the step bound: outcome, crossings and events in order."""
    return (
        r.outcome,
        tuple((c.feature, c.region, c.direction) for c in r.crossings),
        tuple(c.event for c in r.crossings),
    )


def compare(sc, strategy, divisor: float = 50.0):
    """``(same, max |Δt| of the crossings, seconds at T/2, seconds at T/divisor)``."""
    t0 = time.perf_counter()
    coarse = ebvs_hybrid.simulate(sc, strategy=strategy)
    t1 = time.perf_counter()
    fine = ebvs_hybrid.simulate(sc.replace(max_step=sc.frame_period / divisor), strategy=strategy)
    t2 = time.perf_counter()
    same = signature(coarse) == signature(fine)
    dt = max([abs(a.t - b.t) for a, b in zip(coarse.crossings, fine.crossings)] + [0.0]) if same else float("nan")
    return same, dt, t1 - t0, t2 - t1, coarse, fine


def random_starts(name: str, n: int, seed: int):
    sc = ebvs_hybrid.load_scenario(name)
    out = []
    for row in draw_perturbations(sc, 4 * n, seed):
        try:
            out.append(sc.replace(q0=sc.q0 + np.radians(row)))
        except ebvs_hybrid.ModelError:
            continue  # a start the scenario refuses (a feature outside the image...)
        if len(out) == n:
            break
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--n", type=int, default=100, help="random starts in all (half paper-5.1 hold, half paper-5.2 predict)"
    )
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--divisor", type=float, default=50.0, help="the fine step bound is T/divisor")
    a = ap.parse_args(argv)

    cases = [(name, ebvs_hybrid.load_scenario(name), st) for name in ebvs_hybrid.scenario_names() for st in STRATEGIES]
    half = a.n // 2
    cases += [(f"paper-5.1 start {i}", sc, "hold") for i, sc in enumerate(random_starts("paper-5.1", half, a.seed))]
    cases += [
        (f"paper-5.2 start {i}", sc, "predict")
        for i, sc in enumerate(random_starts("paper-5.2", a.n - half, a.seed + 1))
    ]

    n_same, n_shipped_same, n_shipped, worst_dt, cost = 0, 0, 0, 0.0, [0.0, 0.0]
    for label, sc, st in cases:
        same, dt, tc, tf, coarse, fine = compare(sc, st, a.divisor)
        shipped = "start" not in label
        n_same += same
        n_shipped += shipped
        n_shipped_same += same and shipped
        worst_dt = max(worst_dt, dt) if same else worst_dt
        cost[0] += tc
        cost[1] += tf
        if shipped or not same:
            print(
                f"{label:22s} {st:8s} {'same' if same else 'DIFFERENT'}  outcome {coarse.outcome:18s} "
                f"crossings {len(coarse.crossings):2d}  max |dt| {dt:.1e} s  ({tc:.2f} s vs {tf:.2f} s)"
            )
            if not same:
                print("   T/2 :", signature(coarse))
                print(f"   T/{a.divisor:g}:", signature(fine))
    n_random = len(cases) - n_shipped
    print(f"shipped scenarios x strategies: identical event sequences and outcomes: {n_shipped_same}/{n_shipped}")
    print(f"random starts: identical event sequences and outcomes: {n_same - n_shipped_same}/{n_random}")
    print(
        f"identical event sequences and outcomes: {n_same}/{len(cases)}; largest crossing-time difference {worst_dt:.1e} s; "
        f"time at T/2 {cost[0]:.1f} s, at T/{a.divisor:g} {cost[1]:.1f} s"
    )
    return 0 if n_same == len(cases) else 1


if __name__ == "__main__":
    raise SystemExit(main())
