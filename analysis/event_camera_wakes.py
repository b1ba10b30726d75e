"""False wakes of the event camera's motion rule (issue 21, item 4): random starts on static targets.

On a static target every wake (``region = "motion"``, :mod:`ebvs_hybrid.hybrid.wake`) is false:
nothing but the arm moved. For each scenario × strategy, ``--n`` seeded random starts (the
sweeps' perturbation draws, invalid starts redrawn) run on ``--engine`` (sampled: the full
emulation; continuous: the ideal sensor, the wake guard) with the frame camera and with the
event camera; the table gives the runs with a wake, the wakes, and the runs whose outcome or
region-event sequence (feature, region, direction) differs from the frame camera's (the
paper stories kept), the runs converged with each camera, and the tracker's largest error
(the sampled engine's; none for the ideal sensor). On ``moving-target`` the wakes are true
ones (the plate is pushed).

    .venv/bin/python analysis/event_camera_wakes.py --n 50 [--scenarios paper-5.1,paper-5.2] [--engine continuous]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

import ebvs_hybrid
from ebvs_hybrid.hybrid.wake import WAKE_REGION
from ebvs_hybrid.model.sensor import SensorModel
from ebvs_hybrid.scenario.perturbation import draw_valid_perturbations


def story(r):
    return r.outcome, [(c.feature, c.region, c.direction) for c in r.events if c.region != WAKE_REGION]


def row(name: str, strategy: str, n: int, seed: int, engine: str = "sampled") -> dict:
    sc = ebvs_hybrid.load_scenario(name)
    ev = sc.replace(sensor=SensorModel(kind="event-camera"))
    draws = draw_valid_perturbations(name, n, seed)
    starts = [sc.q0 + np.radians(dq) for dq, bad in zip(draws.dq, draws.invalid) if not bad]
    woke = wakes = differ = conv_frame = conv_event = 0
    err = []
    for q0 in starts:
        a = ebvs_hybrid.simulate(sc, strategy=strategy, engine=engine, q0=q0)
        b = ebvs_hybrid.simulate(ev, strategy=strategy, engine=engine, q0=q0)
        n_wakes = sum(c.region == WAKE_REGION for c in b.crossings)
        woke += n_wakes > 0
        wakes += n_wakes
        differ += story(a) != story(b)
        conv_frame += a.converged
        conv_event += b.converged
        tracker = b.extra["event_camera"].summary()["tracker_error_px"] if "event_camera" in b.extra else {}
        if tracker.get("max") is not None:
            err.append(tracker["max"])
    return {
        "scenario": name,
        "strategy": strategy,
        "engine": engine,
        "runs": len(starts),
        "runs_woken": int(woke),
        "wakes": int(wakes),
        "story_differs": int(differ),
        "converged_frame": int(conv_frame),
        "converged_event": int(conv_event),
        "tracker_max_px": float(np.max(err)) if err else None,
        "tracker_max_median_px": float(np.median(err)) if err else None,
    }


def tracker(r) -> str:
    if r["tracker_max_px"] is None:
        return "- (ideal sensor)"
    return f"{r['tracker_max_px']:.2f} ({r['tracker_max_median_px']:.2f})"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=50)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scenarios", default="paper-5.1,paper-5.2")
    p.add_argument("--strategies", default="hold,predict,odometry")
    p.add_argument("--engine", default="sampled", choices=["sampled", "continuous"])
    p.add_argument("--json", default=None)
    a = p.parse_args(argv)
    print(
        "| scenario | strategy | runs | runs woken | wakes | story differs | converged frame / event | tracker max px (median) |"
    )
    print("|---|---|---|---|---|---|---|---|", flush=True)
    rows = []
    for name in a.scenarios.split(","):
        for s in a.strategies.split(","):
            r = row(name, s, a.n, a.seed, a.engine)
            rows.append(r)
            print(
                f"| {r['scenario']} | {r['strategy']} | {r['runs']} | {r['runs_woken']} | {r['wakes']} | "
                f"{r['story_differs']} | {r['converged_frame']} / {r['converged_event']} | {tracker(r)} |",
                flush=True,
            )
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
