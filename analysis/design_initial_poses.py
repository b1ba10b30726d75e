"""How the paper scenarios' initial joint configurations were chosen.

The seed gives neither the initial poses nor the target geometry. A candidate start is a
displacement of the camera from its desired pose, ``c*Mc = transl(t) rpy(r)`` (desired-camera
frame) solved by inverse kinematics from ``q*``, or a small joint perturbation of a start
found before. A start is kept only when it tells the seed's story on every engine:

- ``paper-5.1`` (``hold``, seed §5.1): 6 events and 3 OFF intervals, converged: E1 a feature
  leaves the band, then features bounce off the band twice (in, out, in, out), and E6 a
  feature enters its square; the same event sequence on the sampled engine at 25 and at 100
  frames/s (``Scenario.with_frame_period``, the dwell fixed in seconds) and on the certified
  continuous engine, with its default step bound and with a 1 ms one;
- ``paper-5.2`` (``predict``, seed §5.2): 2 events and 1 OFF interval, converged, and fewer
  images than ``ibvs``, on the same engines.

Run (prints each accepted start as one JSON line; ``--around`` perturbs the scenario's own
start by ``--sigma`` degrees per joint instead of drawing displacements):

    .venv/bin/python analysis/design_initial_poses.py paper-5.1 --n 400 [--around --sigma 1]
"""

from __future__ import annotations

import argparse
import json
import sys
from multiprocessing import Pool

import numpy as np

import ebvs_hybrid
from ebvs_hybrid.errors import EbvsError
from ebvs_hybrid.model import geometry as sm

SEED_51 = [("band", "out"), ("band", "in"), ("band", "out"), ("band", "in"), ("band", "out"), ("square", "in")]
STRATEGY = {"paper-5.1": "hold", "paper-5.2": "predict"}


def start_from_displacement(sc, t, rpy_deg):
    wMc_star = sc.robot.fkine(sc.q_star) @ sc.eMc
    goal = wMc_star @ sm.transl(*t) @ sm.rpy2tr(*np.radians(rpy_deg))
    return sc.robot.ikine(goal, sc.q_star, eMc=sc.eMc)


def tells_the_story(name: str, m: dict) -> bool:
    """The seed's qualitative result for one run's metrics."""
    if not m["converged"]:
        return False
    seq = [(e["region"], e["direction"]) for e in m["events"]]
    if name == "paper-5.1":
        return seq == SEED_51 and m["off_intervals"] == 3
    return m["n_events"] == 2 and m["off_intervals"] == 1


def sequence(m: dict) -> list:
    return [(e["feature"], e["region"], e["direction"]) for e in m["events"]]


def candidate(name: str, seed: int, around: bool, sigma: float):
    rng = np.random.default_rng(seed)
    sc = ebvs_hybrid.load_scenario(name)
    if around:
        q0 = sc.q0 + np.radians(rng.normal(0.0, sigma, sc.q0.shape))
    else:
        t = rng.uniform([-0.25, -0.25, -0.15], [0.25, 0.25, 0.4])
        r = rng.uniform([-25, -25, -60], [25, 25, 60])
        q0 = start_from_displacement(sc, t, r)
    return sc.replace(q0=np.radians(np.round(np.degrees(q0), 4)))


def evaluate(args):
    name, seed, around, sigma = args
    try:
        sc = candidate(name, seed, around, sigma)
    except EbvsError:
        return None
    obs = ebvs_hybrid.servo.plant.Plant.from_scenario(sc).observe(sc.q0)
    mem = sc.regions.membership(obs.uv)
    if mem[:, 0].sum() != 1 or mem[:, 1].any():  # exactly one feature in the band at the start
        return None
    key = STRATEGY[name]
    runs = [
        ("sampled 25 fps", sc, "sampled"),
        ("sampled 100 fps", sc.with_frame_period(0.01), "sampled"),
        ("continuous", sc, "continuous"),
        ("continuous, 1 ms step", sc.replace(max_step=1e-3), "continuous"),
    ]
    seqs = {}
    for label, s, engine in runs:  # cheapest first: most candidates fail on the first run
        m = ebvs_hybrid.simulate(s, strategy=key, engine=engine).metrics
        if not tells_the_story(name, m):
            return None
        seqs[label] = sequence(m)
    if len({json.dumps(v) for v in seqs.values()}) != 1:
        return None
    ibvs = ebvs_hybrid.simulate(sc, strategy="ibvs", engine="sampled").metrics
    mine = ebvs_hybrid.simulate(sc, strategy=key, engine="sampled").metrics
    if not ibvs["converged"] or (name == "paper-5.2" and ibvs["images_processed"] <= mine["images_processed"]):
        return None
    return {"seed": seed, "q0_deg": np.degrees(sc.q0).round(4).tolist(), "events": seqs["sampled 25 fps"]}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario", choices=sorted(STRATEGY))
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--seed0", type=int, default=0)
    ap.add_argument(
        "--around", action="store_true", help="perturb the scenario's start instead of drawing displacements"
    )
    ap.add_argument("--sigma", type=float, default=1.0, help="joint perturbation with --around (deg)")
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args(argv)
    tasks = [(a.scenario, a.seed0 + i, a.around, a.sigma) for i in range(a.n)]
    with Pool(a.workers) as pool:
        for o in pool.imap_unordered(evaluate, tasks):
            if o is not None:
                print(json.dumps(o), flush=True)


if __name__ == "__main__":
    sys.exit(main())
