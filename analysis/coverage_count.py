"""How many runs of the issue's grid ``backend="compiled"`` covers, on each engine.

The grid (issue "One model, one automaton"): {paper-5.1, paper-5.2, moving-target} × every
registered strategy × {default, hold_frame camera, prediction path camera-line, smooth switch,
40 ms delay} × {sampled, continuous}; a run the engine refuses on every backend (a delay with a
strategy the continuous engine cannot delay) is not counted. Prints the count and what is
refused, with why::

    python analysis/coverage_count.py
"""

from __future__ import annotations

import collections

import ebvs_hybrid
from ebvs_hybrid.engines.continuous import backends as continuous_backends
from ebvs_hybrid.engines.sampled.compiled import CompiledBackend
from ebvs_hybrid.hybrid.strategies import REGISTRY

OPTIONS = {
    "default": {},
    "hold frame camera": {"hold_frame": "camera"},
    "camera-line": {"prediction_path": "camera-line"},
    "smooth switch": {"smooth_mu": 10.0},
    "40 ms delay": {"delay_s": 0.04},
}


def main() -> int:
    total, covered, why = 0, 0, collections.Counter()
    for name in ("paper-5.1", "paper-5.2", "moving-target"):
        base = ebvs_hybrid.load_scenario(name)
        for strategy in REGISTRY:
            for option, changes in OPTIONS.items():
                sc = base.replace(**changes)
                for engine in ("sampled", "continuous"):
                    if engine == "continuous" and option == "40 ms delay":
                        try:
                            ebvs_hybrid.simulate(
                                sc.replace(t_max=0.01), strategy=strategy, engine=engine, backend="reference"
                            )
                        except ebvs_hybrid.EbvsError:
                            continue  # the engine delays only the trigger rules
                    total += 1
                    if engine == "sampled":
                        reason = CompiledBackend.why_not(sc, strategy)
                    else:
                        reason = continuous_backends.why_not(sc, strategy)
                    if reason is None:
                        covered += 1
                    else:
                        why[f"{engine}: {reason}"] += 1
    print(f"compiled covers {covered} of {total} runs")
    for reason, n in why.most_common():
        print(f"  {n:3d}  {reason}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
