"""The continuous engine's step bound changes its cost, not its results.

Every shipped scenario with ibvs, hold and predict: the same outcome and the same crossings
(feature, region, direction, event flag, in order; times within 1e-6 s) at the default
``max_step = T/2`` and at ``T/10``. (``analysis/max_step_invariance.py`` checks ``T/50`` and
random starts.) The moving target's horizon is cut to 3 s: predict waits there until
``t_max`` for an event that never comes.
"""

import numpy as np
import pytest

import ebvs_hybrid


def _key(r):
    return r.outcome, [(c.feature, c.region, c.direction, c.event) for c in r.crossings]


@pytest.mark.parametrize("strategy", ["ibvs", "hold", "predict"])
@pytest.mark.parametrize("name", ebvs_hybrid.scenario_names())
def test_event_sequence_and_outcome_do_not_depend_on_max_step(paper_runs, name, strategy):
    sc = ebvs_hybrid.load_scenario(name)
    if sc.target_motion is not None:
        sc = sc.replace(t_max=3.0)
    coarse = paper_runs.get((name, strategy, "continuous")) or ebvs_hybrid.simulate(sc, strategy=strategy)
    fine = ebvs_hybrid.simulate(sc.replace(max_step=sc.frame_period / 10), strategy=strategy)
    assert _key(coarse) == _key(fine)
    np.testing.assert_allclose([c.t for c in coarse.crossings], [c.t for c in fine.crossings], atol=1e-6)
