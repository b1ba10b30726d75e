"""One run of a scenario on an engine: :func:`simulate`, the toolkit's front door.

Both engines drive the same automaton (:mod:`ebvs_hybrid.hybrid.automaton`); docs/engines.md
states what each guarantees.

>>> from ebvs_hybrid.engines.api import simulate
>>> simulate("paper-5.2", strategy="ibvs", engine="sampled").metrics["converged"]
True
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

from numpy.typing import ArrayLike

from ebvs_hybrid.engines import Engine
from ebvs_hybrid.engines.work import check_work
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.hybrid.modes import Strategy
from ebvs_hybrid.scenario.definition import Scenario, is_complex, load_scenario

if TYPE_CHECKING:
    from ebvs_hybrid.hybrid.results import SimulationResult


def simulate(
    scenario: Scenario | str | os.PathLike,
    strategy: str | None = None,
    engine: str | None = None,
    q0: ArrayLike | None = None,
    backend: str = "auto",
) -> SimulationResult:
    """Run one scenario (a :class:`Scenario`, a built-in name or a TOML path) with a strategy
    (any plug-in of :data:`ebvs_hybrid.hybrid.strategies.REGISTRY`: the eight built-in ``ibvs``,
    ``hold``, ``predict``, ``odometry``, ``predict-fov``, ``periodic``, ``threshold`` and
    ``self-triggered``, or one registered by the user; default the scenario's own) on an engine
    (``continuous``, ``sampled``; default the scenario's own, ``continuous`` unless its file
    says ``engine = "sampled"``, as a start written by ``ebvs falsify`` does) on a ``backend``, ``auto`` (the default) the fastest that
    covers the run: the sampled engine's ``compiled``, ``vm``, ``reference``; the continuous
    engine's ``compiled``, ``reference``."""
    sc = load_scenario(scenario)
    strategy = sc.strategy if strategy is None else strategy
    engine = sc.engine if engine is None else engine
    try:
        strategy = Strategy(strategy)
    except ValueError:
        raise ModelError("strategy", strategy, "one of " + ", ".join(s.value for s in Strategy)) from None
    try:
        engine = Engine(engine)
    except ValueError:
        raise ModelError("engine", engine, "one of " + ", ".join(e.value for e in Engine)) from None
    if q0 is not None:  # a start of the right shape; NaN is allowed (the run ends as non_finite_state)
        import numpy as np

        allowed = f"{sc.q0.shape[0]} joint angles in radians"
        if is_complex(q0):
            raise ModelError("q0", q0, allowed + " (real numbers)")
        try:
            arr = np.asarray(q0, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise ModelError("q0", q0, allowed) from None
        if arr.shape != sc.q0.shape:
            raise ModelError("q0", q0, allowed)
        q0 = arr
    check_work(sc, engine.value)  # before any work: what cannot finish is refused
    if engine is Engine.SAMPLED:
        from ebvs_hybrid.engines.sampled.driver import run_sampled

        return run_sampled(sc, strategy, q0=q0, backend=backend)
    from ebvs_hybrid.engines.continuous.driver import run_continuous

    return run_continuous(sc, strategy, q0=q0, backend=backend)
