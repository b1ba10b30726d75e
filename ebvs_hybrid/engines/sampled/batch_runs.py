"""``simulate_batch`` for the strategies the array driver does not drive: run by run.

The frame loop over arrays (:class:`~ebvs_hybrid.engines.sampled.frame_loop.FrameLoop`) applies
the region detector's rules and the trigger rules' image clocks to every column at once; a run
with a delay or processing time (the single-run driver's queue of commands) is run start by
start through the single-run driver instead, and its metrics are gathered into
the same :class:`~ebvs_hybrid.engines.sampled.batch.BatchResult` columns (a start the scenario
rejects is ``invalid_start``, as in the array driver).

Example
-------
>>> import numpy as np
>>> from ebvs_hybrid.scenario.definition import load_scenario
>>> sc = load_scenario("paper-5.1").replace(image_every=4)
>>> m, valid, crossings = metrics_by_run(sc, "periodic", sc.q0[None, :], "auto")
>>> m["images_processed"].tolist(), bool(valid[0])
([13], True)
"""

from __future__ import annotations

import numpy as np

from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.hybrid.metrics import empty_metrics, metric_row

__all__ = ["metrics_by_run"]


def metrics_by_run(sc, strategy, q0s: np.ndarray, backend) -> tuple[dict, np.ndarray, list]:
    """``(metrics, valid, crossings)`` of the starts ``q0s`` ``(N, n)``, each run by
    :func:`~ebvs_hybrid.engines.sampled.driver.run_sampled` (the columns of
    :data:`~ebvs_hybrid.hybrid.metrics.METRIC_NAMES`, :func:`~ebvs_hybrid.hybrid.metrics.metric_row`)."""
    from ebvs_hybrid.engines.sampled.driver import run_sampled

    N = len(q0s)
    metrics = empty_metrics(N)
    valid = np.zeros(N, bool)
    crossings: list = [[] for _ in range(N)]
    for i, q in enumerate(q0s):
        try:
            sc_i = sc.replace(q0=q)
        except ModelError:
            continue
        r = run_sampled(sc_i, strategy, backend=backend)
        valid[i] = True
        crossings[i] = list(r.crossings)
        for key, value in metric_row(r.metrics).items():
            metrics[key][i] = value
    return metrics, valid, crossings
