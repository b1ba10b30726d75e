"""The metrics of every built-in scenario x built-in strategy x engine, as one JSON file.

Run it before and after a change that should not change behaviour, then compare the files
(``--compare A B`` prints every metric that differs beyond 1e-9 relative)::

    python analysis/behaviour_snapshot.py before.json      # on the old commit
    python analysis/behaviour_snapshot.py after.json       # on the new one
    python analysis/behaviour_snapshot.py --compare before.json after.json

``--no-limits`` runs the ideal arm (the built-in scenarios with ``limits = false``): what the
toolkit computed before the PA-10's speed limits; ``--compare`` leaves out the metrics only
the newer file has (a metric added since is not a change of behaviour).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import ebvs_hybrid

STRATEGIES = ("ibvs", "hold", "predict", "odometry", "predict-fov")
ENGINES = ("continuous", "sampled")


def snapshot(limits: bool = True) -> dict:
    out = {}
    for name in ebvs_hybrid.scenario_names():
        sc = ebvs_hybrid.load_scenario(name)
        sc = sc if limits else sc.replace(limits=False)
        for strategy in STRATEGIES:
            for engine in ENGINES:
                key = f"{name}/{strategy}/{engine}"
                try:
                    out[key] = dict(ebvs_hybrid.simulate(sc, strategy=strategy, engine=engine).metrics)
                except ebvs_hybrid.EbvsError as exc:
                    out[key] = {"error": str(exc)}
    return out


def _same(u, v, rel: float = 1e-9) -> bool:
    """Equal to ``rel`` relative (floats inside lists and dicts too); a missing float is NaN
    or None alike (the metrics once wrote None for a missing inter-event time)."""
    missing = lambda x: x is None or (isinstance(x, float) and math.isnan(x))
    if missing(u) and missing(v):
        return True
    if isinstance(u, (int, float)) and isinstance(v, (int, float)) and not isinstance(u, bool):
        return math.isclose(u, v, rel_tol=rel, abs_tol=1e-12)
    if isinstance(u, dict) and isinstance(v, dict):
        return u.keys() == v.keys() and all(_same(u[k], v[k], rel) for k in u)
    if isinstance(u, list) and isinstance(v, list):
        return len(u) == len(v) and all(_same(a, b, rel) for a, b in zip(u, v))
    return u == v


def compare(a: dict, b: dict, rel: float = 1e-9) -> list[str]:
    diffs = [f"{k}: only in one file" for k in sorted(set(a) ^ set(b))]
    for k in sorted(set(a) & set(b)):
        diffs += [
            f"{k} {m}: {a[k].get(m)!r} -> {b[k].get(m)!r}"
            for m in sorted(set(a[k]) | (set(b[k]) if "error" in a[k] else set()))
            if not _same(a[k].get(m), b[k].get(m), rel)
        ]
    return diffs


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", nargs="?", help="the JSON file to write")
    p.add_argument("--compare", nargs=2, metavar=("A", "B"))
    p.add_argument("--rel", type=float, default=1e-9, help="relative tolerance of --compare (default 1e-9)")
    p.add_argument("--no-limits", action="store_true", help="the ideal arm: every scenario with limits = false")
    a = p.parse_args(argv)
    if a.compare:
        diffs = compare(*(json.loads(Path(f).read_text()) for f in a.compare), rel=a.rel)
        print("\n".join(diffs) or "no differences")
        return 1 if diffs else 0
    snap = snapshot(limits=not a.no_limits)
    with open(a.out, "w") as f:
        json.dump(snap, f, indent=1, sort_keys=True, default=str)
    print(f"{len(snap)} runs written to {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
