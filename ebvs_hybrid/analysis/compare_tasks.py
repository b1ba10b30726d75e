"""The work of ``ebvs compare`` as tasks for the sweep's executors (:mod:`ebvs_hybrid.analysis.executors`).

A *job* is one configuration's batch: a scenario (the configuration's fields already set,
e.g. ``image_every``, ``sigma``, ``delay_s``), a strategy and the starts ``q0s`` ``(N, 7)``.
:func:`split` cuts it into the tasks the executors run, following what
:func:`~ebvs_hybrid.engines.sampled.batch.simulate_batch` does with it:

- every strategy without a delay (the region rules, ``ibvs`` and the trigger rules' image
  clocks) runs all starts in one frame loop over arrays: one task for the job (the array
  driver's result depends on no split);
- every run with a delay or a processing time runs start by start (:func:`~ebvs_hybrid.engines.sampled.batch.runs_start_by_start`): one task
  per start.

A task is ``(index, scenario, strategy, q0s)``; :func:`run_task` returns ``(index, metrics,
valid)``, the columns of :class:`~ebvs_hybrid.engines.sampled.batch.BatchResult` for its
starts. :func:`run_jobs` gathers the tasks as they complete, in any order, and puts each
job's columns back in start order, so the result is the same for any executor and any
number of workers (each task's result depends on the task alone).

Example
-------
>>> import numpy as np
>>> from ebvs_hybrid.analysis.executors import LocalExecutor
>>> from ebvs_hybrid.scenario.definition import load_scenario
>>> sc = load_scenario("paper-5.1")
>>> q0s = np.stack([sc.q0, sc.q0])
>>> [len(split(0, sc, s, q0s)) for s in ("hold", "periodic")]
[1, 1]
>>> len(split(0, sc.replace(delay_s=0.04), "hold", q0s))  # a delay: start by start
2
>>> (metrics, valid), = run_jobs(LocalExecutor(1), [(sc, "periodic", q0s)])
>>> metrics["images_processed"].tolist(), valid.tolist()
([13, 13], [True, True])
"""

from __future__ import annotations

import numpy as np

__all__ = ["split", "run_task", "run_jobs"]


def split(job: int, sc, strategy: str, q0s: np.ndarray) -> list[tuple]:
    """The tasks ``(job, scenario, strategy, block)`` of one job: one block of all starts, or
    one block per start when the batch runs start by start (module docstring)."""
    from ebvs_hybrid.engines.sampled.batch import runs_start_by_start

    if runs_start_by_start(sc, strategy):
        return [(job, sc, strategy, q0s[i : i + 1]) for i in range(len(q0s))]
    return [(job, sc, strategy, q0s)]


def run_task(task: tuple) -> tuple[int, dict, np.ndarray]:
    """``(index, metrics, valid)`` of the task ``(index, scenario, strategy, q0s)``: its starts
    through :func:`~ebvs_hybrid.engines.sampled.batch.simulate_batch` (sampled engine)."""
    from ebvs_hybrid.engines.sampled.batch import simulate_batch

    index, sc, strategy, q0s = task
    b = simulate_batch(sc, q0=q0s, strategy=strategy)
    return index, b.metrics, b.valid


def run_jobs(executor, jobs: list[tuple]) -> list[tuple[dict, np.ndarray]]:
    """``(metrics, valid)`` per job ``(scenario, strategy, q0s)``, every task on ``executor``
    (``imap_unordered``); each job's columns in the order of its starts."""
    tasks: list[tuple] = []
    owner: list[int] = []
    for j, (sc, strategy, q0s) in enumerate(jobs):
        for _, *rest in split(j, sc, strategy, np.asarray(q0s, dtype=float)):
            owner.append(j)
            tasks.append((len(tasks), *rest))
    parts: list = [None] * len(tasks)
    for index, metrics, valid in executor.imap_unordered(run_task, tasks):
        parts[index] = (metrics, valid)
    out = []
    for j in range(len(jobs)):
        mine = [parts[k] for k in range(len(tasks)) if owner[k] == j]
        keys = mine[0][0].keys()
        metrics = {key: np.concatenate([m[key] for m, _ in mine]) for key in keys}
        out.append((metrics, np.concatenate([v for _, v in mine])))
    return out
