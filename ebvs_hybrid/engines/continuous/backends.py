"""Which model computes a continuous run's numbers: the backends of the continuous engine.

``auto`` (the default) takes the compiled model (:mod:`~ebvs_hybrid.engines.continuous.compiled_model`)
where it covers the run (:func:`why_not` is None) and the reference model
(:class:`~ebvs_hybrid.engines.continuous.models.ReferenceModel`) otherwise; both meet the
contract of docs/engines.md and agree to 1e-9 (tests/test_continuous_backends.py).

>>> from ebvs_hybrid.scenario.definition import load_scenario
>>> why_not(load_scenario("paper-5.1"), "hold") is None
True
"""

from __future__ import annotations

import numpy as np

from ebvs_hybrid.engines.compiled_coverage import strategy_not_covered
from ebvs_hybrid.engines.continuous.compiled_model import CompiledModel
from ebvs_hybrid.engines.continuous.models import ReferenceModel
from ebvs_hybrid.errors import ModelError

__all__ = ["BACKENDS", "select_model", "why_not"]

BACKENDS = ("auto", "reference", "compiled")


# ----------------------------------------------------------------------- coverage
def why_not(scenario, strategy) -> str | None:
    """None when the compiled model covers ``scenario`` with ``strategy``, else why not: what
    the flow kernel cannot model. That is a plug-in whose flows the kernel lacks
    (:func:`~ebvs_hybrid.engines.compiled_coverage.strategy_not_covered`) and a robot whose
    joints are not its DH rows. Every other scenario field is covered by construction: the kernel's spec reads the
    dynamics' constants from the scenario (:meth:`ContinuousSpec.from_automaton
    <ebvs_hybrid.engines.codegen.flow_kernel.ContinuousSpec.from_automaton>`: a moving target's
    rest pose, its plate's pose and the frame's pixel noise inputs at each evaluation time,
    the joint-velocity servo's lag and acceleration limits with its rates in the state),
    the driver owns the rest
    for every model; ``tests/test_coverage_fields.py`` moves each field off its value and holds the
    two models together."""
    why = strategy_not_covered(strategy)
    if why is not None:
        return why
    if np.asarray(scenario.robot.dh).shape[0] != np.shape(scenario.q0)[0]:
        return "robot and start of different sizes"
    return None


def select_model(backend, aut):
    """The model for ``backend`` (``auto``: compiled where it covers the run, else reference);
    a :class:`ModelError` for an unknown backend or a compiled backend that does not cover it."""
    if backend not in BACKENDS:
        raise ModelError("backend", backend, "one of " + ", ".join(BACKENDS) + " (continuous engine)")
    reason = None if backend == "reference" else why_not(aut.scenario, aut.strategy)
    if backend == "compiled" and reason is not None:
        raise ModelError("backend", backend, f"a backend that covers this run ({reason}): auto, reference")
    if backend == "reference" or reason is not None:
        return ReferenceModel(aut)
    return CompiledModel(aut)
