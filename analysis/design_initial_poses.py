"""How the paper scenarios' initial joint configurations were chosen.

The seed gives neither the initial poses nor the target geometry. We parametrise the start
as a displacement of the camera from its desired pose, ``c*Mc = transl(t) rpy(r)``
(desired-camera frame), solve the inverse kinematics from ``q*``, and draw displacements at
random (seeded) until a start reproduces the seed's qualitative behaviour on the sampled
engine:

- ``paper-5.1``: exactly one feature in the border band at the start; with ``hold`` at
  least two OFF intervals (the features bounce off the band, E1–E6) and convergence;
- ``paper-5.2``: exactly one feature in the band at the start; with ``predict`` one OFF
  interval and two events, and convergence.

Both must also converge with ``ibvs`` and on the continuous engine. Run:

    .venv/bin/python analysis/design_initial_poses.py paper-5.1 --n 400
"""

from __future__ import annotations

import argparse
import sys
from multiprocessing import Pool

import numpy as np

import ebvs_hybrid
from ebvs_hybrid import geometry as sm
from ebvs_hybrid.errors import EbvsError


def start_from_displacement(sc, t, rpy_deg):
    wMc_star = sc.robot.fkine(sc.q_star) @ sc.eMc
    goal = wMc_star @ sm.transl(*t) @ sm.rpy2tr(*np.radians(rpy_deg))
    return sc.robot.ikine(goal, sc.q_star, eMc=sc.eMc)


def evaluate(args):
    name, seed = args
    rng = np.random.default_rng(seed)
    sc = ebvs_hybrid.load_scenario(name)
    t = rng.uniform([-0.25, -0.25, -0.15], [0.25, 0.25, 0.4])
    r = rng.uniform([-25, -25, -60], [25, 25, 60])
    try:
        q0 = start_from_displacement(sc, t, r)
        sc = sc.replace(q0=q0)
    except EbvsError:
        return None
    obs = ebvs_hybrid.plant.Plant.from_scenario(sc).observe(sc.q0)
    mem = sc.regions.membership(obs.uv)
    if mem[:, 0].sum() != 1 or mem[:, 1].any():
        return None
    out = {"seed": seed, "t": t.round(4).tolist(), "rpy": r.round(3).tolist(), "q0_deg": np.degrees(q0).round(4).tolist()}
    for strat in ("ibvs", "hold", "predict"):
        m = ebvs_hybrid.simulate(sc, strategy=strat, engine="sampled").metrics
        out[strat] = (m["converged"], m["n_events"], m["off_intervals"], m["images_processed"])
    if not good(name, out):
        return None
    # The behaviour must not be an artefact of one engine or one frame rate: the continuous
    # arc and a 4x faster frame loop must give the same event sequence.
    key = "hold" if name == "paper-5.1" else "predict"
    seqs = []
    for sc_e, engine in ((sc, "sampled"), (sc.with_frame_period(sc.frame_period / 4), "sampled"), (sc, "continuous")):
        m = ebvs_hybrid.simulate(sc_e, strategy=key, engine=engine).metrics
        seqs.append([(e["feature"], e["region"], e["direction"]) for e in m["events"]])
        if not m["converged"]:
            return None
    out["first_event_t"] = m["events"][0]["t"]
    out["sequences"] = seqs
    return out


def good(name, o):
    if o is None or not all(o[s][0] for s in ("ibvs", "hold", "predict")):
        return False
    if name == "paper-5.1":
        return o["hold"][2] >= 2 and o["hold"][1] >= 4 and o["predict"][2] == 1
    return o["predict"][2] == 1 and o["predict"][1] == 2 and o["ibvs"][3] > o["predict"][3]


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario")
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--seed0", type=int, default=0)
    a = ap.parse_args(argv)
    with Pool(2) as pool:
        for o in pool.imap_unordered(evaluate, [(a.scenario, a.seed0 + i) for i in range(a.n)]):
            if good(a.scenario, o) and o["sequences"][0] == o["sequences"][1] == o["sequences"][2]:
                print(o, flush=True)
            elif o is not None:
                print("near:", o, file=sys.stderr, flush=True)


if __name__ == "__main__":
    sys.exit(main())
