"""The sampled engine's driver over arrays of runs (:class:`ebvs_hybrid.engines.sampled.frame_loop.FrameLoop`).

Many runs share one frame loop and leave it at different frames. Each run's record (its
outcome, frames, images, the mode at every frame, its crossing log) is held against the
single-run driver on the same start (``run_sampled``, which is written against the
automaton's own state), on a batch mixing runs that converge, time out, jump and chatter
with starts that end at frame 0 (within the tolerance, past a joint limit, past the image
border, non-finite) and starts the ``admit`` test leaves out; and each crossing log is a
valid one (frame times, ``j`` one per crossing, directions and events replayed).
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import random_starts

from ebvs_hybrid import load_scenario
from ebvs_hybrid.engines.sampled.backends import select_backend
from ebvs_hybrid.engines.sampled.driver import run_sampled
from ebvs_hybrid.engines.sampled.frame_loop import FrameLoop
from ebvs_hybrid.engines.sampled.records import MetricsRecord
from ebvs_hybrid.engines.sampled.runs import OUTCOME_CODES
from ebvs_hybrid.hybrid.automaton import Automaton
from ebvs_hybrid.hybrid.jumps import MODE_CODES
from ebvs_hybrid.hybrid.regions import REGION_NAMES

OUTCOME_OF = {code: getattr(o, "value", o) for o, code in OUTCOME_CODES.items()}


def starts(sc, n=9):
    """``n`` perturbed starts, the scenario's, and four that end at frame 0."""
    q = [s.q0 for s in random_starts(sc.name, n)] if n else []
    limit = sc.q0.copy()
    limit[6] = sc.robot.qlim[1][6] + 1e-3  # joint 7 past its limit: joint_limit
    border = sc.q0.copy()
    border[0] = sc.robot.qlim[1][0] + 1e-3  # joint 1 past its limit, the image lost first: feature_left_image
    return np.array(q + [sc.q0, sc.q_star, limit, border, np.full(7, np.nan)])


def run_loop(sc, strategy, q0s, backend, admit=None):
    aut = Automaton(sc, strategy)
    cls = select_backend(backend, sc, aut.strategy)
    K = int(np.ceil(sc.t_max / sc.frame_period)) + 1
    record = MetricsRecord(len(q0s), K, sc.s_star.shape[1])
    return FrameLoop(aut, cls, q0s, record, admit=admit).run()


@pytest.mark.parametrize(
    "name, strategy, backend, n",
    [
        ("paper-5.1", "hold", "compiled", 9),
        ("paper-5.2", "predict", "compiled", 9),
        ("paper-5.1", "ibvs", "compiled", 9),
        ("paper-5.1", "predict", "reference", 2),
    ],
)
def test_each_run_of_the_loop_is_the_single_run(name, strategy, backend, n):
    sc = load_scenario(name)
    q0s = starts(sc, n)
    rec = run_loop(sc, strategy, q0s, backend)
    outcomes = set()
    for i, q0 in enumerate(q0s):
        r = run_sampled(sc, strategy, q0=q0, backend=backend)
        outcomes.add(r.outcome)
        assert (OUTCOME_OF[int(rec.code[i])], int(rec.frames[i]), int(rec.images[i])) == (
            r.outcome,
            r.frames,
            r.images_processed,
        ), i
        codes, beyond = rec.modes([i], r.frames)
        modes = [MODE_CODES[c] for c in codes[0]]
        # the samples whose command acts (the last one's never does; saturated_time_s counts these)
        assert beyond[0][:-1].tolist() == (r.rate_ratio[:-1] > 1.0).tolist(), i
        assert modes == list(r.mode), i
        assert [c.as_dict() for c in rec.crossings[i]] == [c.as_dict() for c in r.crossings], i
    assert {"converged", "feature_left_image", "non_finite_state"} <= outcomes


def test_the_runs_that_end_at_frame_0_end_in_the_engines_order():
    """At frame 0: a non-finite state first, then the faults in FAULTS order, then
    convergence; each leaves after one frame."""
    sc = load_scenario("paper-5.1")
    q0s = starts(sc, 0)[-4:]
    rec = run_loop(sc, "hold", q0s, "compiled")
    assert [OUTCOME_OF[int(c)] for c in rec.code] == [
        "converged",
        "joint_limit",
        "feature_left_image",
        "non_finite_state",
    ]
    assert rec.frames.tolist() == [1, 1, 1, 1]


def test_admit_leaves_starts_out_of_the_record():
    sc = load_scenario("paper-5.2")
    q0s = np.array([sc.q0, sc.q0, sc.q_star])
    rec = run_loop(sc, "predict", q0s, "compiled", admit=lambda q, uv, Pc: np.array([True, False, True]))
    assert rec.frames[1] == -1 and rec.crossings[1] == []
    assert OUTCOME_OF[int(rec.code[0])] == run_sampled(sc, "predict").outcome and rec.frames[2] == 1


@pytest.mark.parametrize("name, strategy", [("zeno-edge", "hold"), ("paper-5.1", "predict")])
def test_every_crossing_log_is_a_valid_one(name, strategy):
    """Crossings at frame times, ``j`` strictly increasing (one per crossing, a lock-end
    switch leaves a gap of one), each direction the flip of its slot and each event flag
    whether "some feature is in ON" flipped, from each run's first membership."""
    sc = load_scenario(name)
    q0s = np.array([s.q0 for s in random_starts(name, 6)] if name.startswith("paper") else [sc.q0])
    rec = run_loop(sc.replace(min_dwell=0.0) if name == "zeno-edge" else sc, strategy, q0s, "compiled")
    aut = Automaton(sc, strategy)
    crossed = 0
    for i, q0 in enumerate(q0s):
        member = aut.initial_state(aut.plant.observe(q0)).member.copy()
        last_j = 0
        for c in rec.crossings[i]:
            k = c.t / sc.frame_period
            assert abs(k - round(k)) < 1e-9 and 0 < round(k) < rec.frames[i]
            assert c.j > last_j
            last_j = c.j
            slot = (c.feature - 1, REGION_NAMES.index(c.region))
            assert member[slot] == (c.direction == "out")
            before = bool(member.any())
            member[slot] = c.direction == "in"
            assert c.event == (before != bool(member.any()))
            crossed += 1
    assert crossed >= 4
