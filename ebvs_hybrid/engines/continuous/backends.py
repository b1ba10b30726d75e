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

import dataclasses

import numpy as np

from ebvs_hybrid.engines.compiled_coverage import strategy_not_covered, uncertainty_not_covered
from ebvs_hybrid.engines.continuous.compiled_model import CompiledModel
from ebvs_hybrid.engines.continuous.models import ReferenceModel
from ebvs_hybrid.errors import ModelError

__all__ = ["BACKENDS", "select_model", "why_not"]

BACKENDS = ("auto", "reference", "compiled")

# ----------------------------------------------------------------------- coverage
_HANDLED = {
    "name",
    "robot",
    "camera",
    "eMc",
    "s_star",
    "Z_star",
    "q_star",
    "q0",
    "band_px",
    "square_px",
    "lam",
    "frame_period",
    "interaction",
    "beta",
    "tolerance_px",
    "t_max",
    "zeno_jumps",
    "zeno_window",
    "max_step",
    "guard_resolution_px",
    "min_dwell",
    "hysteresis_px",
    "joint_sigma_deg",
    "description",
    "strategy",
    "engine",  # which engine runs it: the caller's choice, not the dynamics
    "hold_frame",
    "prediction_path",
    "adaptive_gain",  # the spec's (k0, k∞, k'0): control.law_gain in the flow kernel
    "uncertainty",  # the spec's focal and depth errors (uncertainty_not_covered: the rest)
    "smooth_mu",  # the spec's μ, the mode vector's t_s and offset: control.smoothed_twist
    "limits",  # the spec's qd_max and saturation: kernel_parts.actuate
    "saturation",
    "sensor",  # the spec's wake_px: the wake guard's margin, gaps and A - A_ego in the flow kernel (hybrid/wake.py)
    "specs",  # read from the finished arc, never by the dynamics
    # the driver's, for every model (image_clock.py): a trigger rule's image instants and the
    # delayed activations of its held commands (refused for any other strategy, on every model)
    "image_every",
    "sigma",
    "trigger_safety",
    "delay_s",
    "processing_s",
    "processing_px_s",
    "roi_margin_px",
}


def why_not(scenario, strategy) -> str | None:
    """None when the compiled model covers ``scenario`` with ``strategy``, else why not: a
    plug-in whose flows the kernel lacks (:func:`~ebvs_hybrid.engines.compiled_coverage.strategy_not_covered`),
    or a scenario field the kernel does not model away from its default (the nominal
    controller model, a static target)."""
    why = strategy_not_covered(strategy)
    if why is not None:
        return why
    if np.asarray(scenario.robot.dh).shape[0] != np.shape(scenario.q0)[0]:
        return "robot and start of different sizes"
    why = uncertainty_not_covered(scenario.uncertainty, "continuous")
    if why is not None:
        return why
    for f in dataclasses.fields(scenario):
        if not f.init or f.name in _HANDLED:
            continue
        default = (
            f.default
            if f.default is not dataclasses.MISSING
            else (f.default_factory() if f.default_factory is not dataclasses.MISSING else dataclasses.MISSING)
        )
        val = getattr(scenario, f.name)
        try:
            same = default is not dataclasses.MISSING and not isinstance(val, np.ndarray) and bool(val == default)
        except Exception:
            same = False
        if not same:
            return f"scenario field {f.name} is not at its default"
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
