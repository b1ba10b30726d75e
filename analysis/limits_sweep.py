"""paper-5.1, 1000 perturbed starts (seed 1, the scenario's 2° spread) x ibvs, hold, predict,
with the ideal arm and with the PA-10's speed limits: success rates, events and outcomes
(docs/results.md, *The ideal arm and the PA-10's speed limits*).

    .venv/bin/python analysis/limits_sweep.py
"""

import time

import numpy as np

from ebvs_hybrid import load_scenario, simulate_batch

sc = load_scenario("paper-5.1")
for lim in (False, True):
    for s in ("ibvs", "hold", "predict"):
        t0 = time.time()
        b = simulate_batch(sc.replace(limits=lim), strategy=s, n=1000, seed=1)
        m = b.metrics
        ok = m["converged"][b.valid]
        ev = m["n_events"][b.valid]
        print(
            f"limits={lim} {s}: valid {b.valid.sum()} converged {ok.mean():.3f} events mean {ev.mean():.2f} median {np.median(ev):.0f} "
            f"max_ratio>1 {np.mean(m['max_joint_rate_ratio'][b.valid] > 1):.3f} saturated mean {np.nanmean(m['saturated_time_s'][b.valid]):.3f}s "
            f"outcomes {dict(zip(*np.unique(m['outcome'][b.valid], return_counts=True)))} {time.time() - t0:.1f}s",
            flush=True,
        )
