"""The T → 0 table's outlier (docs/engines.md, under the table): paper-5.1/hold, start 11 of seed 7.

Prints, for the continuous arc and the frame loop at ``T/d``, with the PA-10's limits on and
off: the events' gaps to the arc; the middle blind flight (after the dwell at ≈ 1.6 s): the
translational speed of its held command and the share of its samples beyond the limits; the
band touch that ends it; the last blind flight: its start, feature 4's square margin there,
and its length to the square entry::

    .venv/bin/python analysis/t_to_zero_outlier.py
"""

from __future__ import annotations

import sys

import numpy as np

import ebvs_hybrid
from ebvs_hybrid.servo.plant import Plant

sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
from t_to_zero import starts  # the table's own draws

START, SEED = 11, 7


def describe(r, ref, sc, plant) -> str:
    ev = r.events
    same = [(c.feature, c.region, c.direction) for c in ev] == [(c.feature, c.region, c.direction) for c in ref.events]
    gaps = [round(1e3 * abs(a.t - b.t), 1) for a, b in zip(ev, ref.events)]
    if not same:
        return f"agree False, gaps ms {gaps}"
    t_band, t_square = ev[5].t, ev[7].t  # feature 1's band touch, feature 4's square entry
    mid = np.flatnonzero((r.mode == "OFF_HOLD") & (r.t > 1.62) & (r.t < t_band))
    last = np.flatnonzero((r.mode == "OFF_HOLD") & (r.t > t_band) & (r.t <= t_square))[0]
    beyond = np.mean([plant.rate_ratio(r.q[i], r.twist[i]) > 1 for i in mid])
    g4 = sc.square_px / 2 - np.abs(r.features[last] - sc.s_star).max(axis=0)[3]
    return (
        f"gaps ms {gaps}; middle flight: held |v| {np.linalg.norm(r.twist[mid[0]][:3]):.3f} m/s, "
        f"{100 * beyond:.0f} % beyond the limits, band at {t_band:.4f} s; last flight from {r.t[last]:.4f} s, "
        f"g_square(4) {g4:.1f} px, {t_square - r.t[last]:.3f} s to the square"
    )


def main() -> int:
    q0 = starts("paper-5.1", START + 1, SEED)[START]
    for limits in (True, False):
        sc = ebvs_hybrid.load_scenario("paper-5.1").replace(q0=q0, limits=limits)
        plant = Plant.from_scenario(sc.replace(limits=True))  # the ratio against the PA-10's limits
        ref = ebvs_hybrid.simulate(sc, strategy="hold", engine="continuous")
        print(f"limits {limits}: arc", [(round(c.t, 4), c.feature, c.region, c.direction) for c in ref.events])
        print("  arc  ", describe(ref, ref, sc, plant))
        for d in (4, 8, 16, 32):
            r = ebvs_hybrid.simulate(sc.with_frame_period(sc.frame_period / d), strategy="hold", engine="sampled")
            print(f"  T/{d:<3}", describe(r, ref, sc, plant))
    return 0


if __name__ == "__main__":
    sys.exit(main())
