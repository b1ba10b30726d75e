"""The metrics of every built-in scenario x built-in strategy x engine, as one JSON file.

Run it before and after a change that should not change behaviour, then compare the files
(``--compare A B`` prints every metric that differs beyond 1e-9 relative)::

    python analysis/behaviour_snapshot.py before.json      # on the old commit
    python analysis/behaviour_snapshot.py after.json       # on the new one
    python analysis/behaviour_snapshot.py --compare before.json after.json
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import ebvs_hybrid

STRATEGIES = ("ibvs", "hold", "predict", "odometry", "predict-fov")
ENGINES = ("continuous", "sampled")


def snapshot() -> dict:
    out = {}
    for name in ebvs_hybrid.scenario_names():
        for strategy in STRATEGIES:
            for engine in ENGINES:
                key = f"{name}/{strategy}/{engine}"
                try:
                    out[key] = dict(ebvs_hybrid.simulate(name, strategy=strategy, engine=engine).metrics)
                except ebvs_hybrid.EbvsError as exc:
                    out[key] = {"error": str(exc)}
    return out


def _same(u, v) -> bool:
    if isinstance(u, float) and isinstance(v, float):
        return (math.isnan(u) and math.isnan(v)) or math.isclose(u, v, rel_tol=1e-9, abs_tol=1e-12)
    return u == v


def compare(a: dict, b: dict) -> list[str]:
    diffs = [f"{k}: only in one file" for k in sorted(set(a) ^ set(b))]
    for k in sorted(set(a) & set(b)):
        diffs += [
            f"{k} {m}: {a[k].get(m)!r} -> {b[k].get(m)!r}"
            for m in sorted(set(a[k]) | set(b[k]))
            if not _same(a[k].get(m), b[k].get(m))
        ]
    return diffs


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", nargs="?", help="the JSON file to write")
    p.add_argument("--compare", nargs=2, metavar=("A", "B"))
    a = p.parse_args(argv)
    if a.compare:
        diffs = compare(*(json.loads(Path(f).read_text()) for f in a.compare))
        print("\n".join(diffs) or "no differences")
        return 1 if diffs else 0
    snap = snapshot()
    with open(a.out, "w") as f:
        json.dump(snap, f, indent=1, sort_keys=True, default=str)
    print(f"{len(snap)} runs written to {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
