"""The image clocks of many runs (engines/sampled/image_clocks.py): in the frame loop over
arrays every run's modes, frame by frame, are those of its single run (SingleRun._sample),
for each trigger rule, with the reset in array form or run by run."""

from dataclasses import dataclass

import numpy as np
import pytest

from ebvs_hybrid.engines.sampled.backends import select_backend
from ebvs_hybrid.engines.sampled.batch import simulate_batch
from ebvs_hybrid.engines.sampled.driver import run_sampled
from ebvs_hybrid.engines.sampled.frame_loop import FrameLoop
from ebvs_hybrid.engines.sampled.image_clocks import ImageClocks
from ebvs_hybrid.engines.sampled.records import MetricsRecord
from ebvs_hybrid.hybrid.automaton import MODES, Automaton
from ebvs_hybrid.hybrid.modes import Strategy
from ebvs_hybrid.hybrid.strategies import REGISTRY, register
from ebvs_hybrid.hybrid.strategies.triggered import PERIODIC, TriggerPlugin
from ebvs_hybrid.scenario.perturbation import draw_valid_perturbations


def _modes_in_a_batch(sc, strategy, q0s, backend):
    aut = Automaton(sc, strategy)
    K = int(np.ceil(sc.t_max / sc.frame_period)) + 1
    rec = MetricsRecord(len(q0s), K, sc.s_star.shape[1])
    FrameLoop(aut, select_backend(backend, sc, strategy), q0s, rec).run()
    return [rec.modes([i], rec.frames[i])[0][0].tolist() for i in range(len(q0s))]


def _single_modes(sc, strategy, q0, backend):
    r = run_sampled(sc.replace(q0=q0), strategy, backend=backend)
    return [[m.value for m in MODES].index(v) for v in r.mode]


@pytest.mark.parametrize(
    "strategy, changes", [("periodic", dict(image_every=3)), ("threshold", dict(sigma=0.6)), ("self-triggered", {})]
)
@pytest.mark.parametrize("backend", ["compiled", "reference"])
def test_every_run_switches_as_alone(paper51, strategy, changes, backend):
    sc = paper51.replace(**changes)
    q0s = sc.q0[None] + np.radians(draw_valid_perturbations(sc, 4, 3).dq)
    batch = _modes_in_a_batch(sc, strategy, q0s, backend)
    for i, q0 in enumerate(q0s):
        assert batch[i] == _single_modes(sc, strategy, q0, backend), i
    assert any(0 in m and 1 in m for m in batch)  # ON and OFF_HOLD both visited


@dataclass(frozen=True)
class _Halve(TriggerPlugin):
    """A trigger rule whose reset is its own (half the last command held): switched run by run."""

    def enter(self, aut, d, t, resumed):
        return d.replace(mode=self.off_mode, t_entry=t, v_hold=None, v_last=0.5 * d.v_last)


def test_a_reset_of_its_own_is_applied_run_by_run(paper52):
    p = register(_Halve("halve", PERIODIC.off_mode, "halve", "k", kind="periodic"))
    try:
        sc = paper52.replace(image_every=2)
        clocks = ImageClocks(Automaton(sc, "halve"), 1)
        assert not clocks.vector_enter and clocks.every == 2
        q0s = sc.q0[None] + np.radians(draw_valid_perturbations(sc, 3, 1).dq)
        batch = _modes_in_a_batch(sc, "halve", q0s, "compiled")
        b = simulate_batch(sc, q0=q0s, strategy="halve", backend="compiled")
        for i, q0 in enumerate(q0s):
            assert batch[i] == _single_modes(sc, "halve", q0, "compiled")
            one = run_sampled(sc.replace(q0=q0), "halve", backend="compiled")
            assert b.metrics["final_error_px"][i] == pytest.approx(one.metrics["final_error_px"], abs=1e-9)
            assert one.metrics["final_error_px"] != run_sampled(sc.replace(q0=q0), "periodic").metrics["final_error_px"]
    finally:
        REGISTRY.pop(p.name)
        Strategy._members.pop(p.name)
        delattr(Strategy, "HALVE")
