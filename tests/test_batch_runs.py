"""simulate_batch run by run (ebvs_hybrid.engines.sampled.batch_runs): the same metrics as the single runs."""

import numpy as np

import ebvs_hybrid
from ebvs_hybrid.engines.sampled.batch import METRIC_NAMES


def test_a_batch_with_a_delay_is_its_single_runs(paper52):
    sc = paper52.replace(sigma=0.5, delay_s=0.04)
    b = ebvs_hybrid.simulate_batch(sc, n=4, seed=5, strategy="threshold")
    assert set(b.metrics) == set(METRIC_NAMES)
    for i in range(b.n):
        if not b.valid[i]:
            assert b.metrics["outcome"][i] == "invalid_start" and b.metrics["images_processed"][i] == -1
            continue
        r = ebvs_hybrid.simulate(sc.replace(q0=b.q0[i]), "threshold", engine="sampled")
        m = r.metrics
        assert b.metrics["images_processed"][i] == m["images_processed"] and b.metrics["t_final"][i] == m["t_final"]
        assert b.metrics["time_in_mode_OFF_HOLD"][i] == m["time_in_mode"]["OFF_HOLD"]
        assert [c.as_dict() for c in b.crossings[i]] == [c.as_dict() for c in r.crossings]
    assert b.valid.any()


def test_an_invalid_start_is_reported_not_raised(paper51):
    bad = np.vstack([paper51.q0, paper51.q0 + 3.0])  # the second is outside the joint limits
    b = ebvs_hybrid.simulate_batch(paper51.replace(delay_s=0.04), q0=bad, strategy="periodic")
    assert b.valid.tolist() == [True, False] and b.metrics["outcome"][1] == "invalid_start"
