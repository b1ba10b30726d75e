"""Which strategies the compiled backends run: those whose flows the kernels have.

A strategy plug-in declares the flows of its modes (:meth:`StrategyPlugin.flows
<ebvs_hybrid.hybrid.strategies.base.StrategyPlugin.flows>`, a set of
:class:`~ebvs_hybrid.hybrid.strategies.base.Flow`); the kernels of both engines (the sampled
engine's frame kernel, the continuous engine's flow kernel) compute :data:`KERNEL_FLOWS`: ON's
law on the measured image, ``OFF_HOLD``'s held twist (the camera twist ``v_last``, or the
base-frame flange twist ``v_hold``), ``OFF_PREDICT``'s law on a straight-path predictor and
``OFF_ODOMETRY``'s law on the odometry prediction (:func:`~ebvs_hybrid.servo.odometry.odometry_points`
of the estimated world points the reset leaves) and ``OFF_PREDICT``'s on a planned path
(:func:`~ebvs_hybrid.servo.fov_path.planned_path_pose` of the waypoints the reset's plan
leaves); a kernel traces the last two only for a strategy with that flow.
Everything else a plug-in does is the drivers', for every backend: its reset
(``Automaton.enter``, whose result the drivers write into the kernel's inputs), its image clock
(a trigger rule's sampler) and its detector lock. So a plug-in is covered by what it is
written against, never by its name: ``periodic``, ``threshold`` and ``self-triggered`` (ON and
the held camera twist) and a user's plug-in with ``OFF_HOLD`` and a reset of its own are, as
``ibvs``, ``hold``, ``predict``, ``odometry`` and ``predict-fov`` (its plan is its reset's;
the prediction along it the kernels' planned path); a plug-in with a view of its own is not.

Example
-------
>>> strategy_not_covered("threshold") is None
True
>>> strategy_not_covered("predict-fov") is None
True
"""

from __future__ import annotations

from ebvs_hybrid.hybrid.strategies import plugin
from ebvs_hybrid.hybrid.strategies.base import Flow
from ebvs_hybrid.servo import fov_path

__all__ = ["KERNEL_FLOWS", "strategy_not_covered", "odometry_flow", "planned_waypoints"]

KERNEL_FLOWS = frozenset(
    {Flow.IBVS, Flow.HELD_TWIST, Flow.STRAIGHT_PATH, Flow.PLANNED_PATH, Flow.ODOMETRY}
)  # what both kernels compute


def strategy_not_covered(strategy) -> str | None:
    """None when the kernels have every flow of ``strategy``'s plug-in, else why not."""
    p = plugin(strategy)
    missing = p.flows() - KERNEL_FLOWS
    if not missing:
        return None
    mode = "ON" if p.off_mode is None else p.off_mode.value
    have = ", ".join(f.value for f in Flow if f in KERNEL_FLOWS)
    return (
        f"strategy {p.name} flows on {', '.join(sorted(f.value for f in missing))} in {mode} (the kernels have {have})"
    )


def odometry_flow(aut) -> bool:
    """Whether the automaton's plug-in flows on ``Flow.ODOMETRY`` (its kernels then trace the
    odometry prediction and take the estimated world points as an input).

    >>> from ebvs_hybrid.hybrid.automaton import Automaton
    >>> from ebvs_hybrid.scenario.definition import load_scenario
    >>> odometry_flow(Automaton(load_scenario("paper-5.1"), "odometry"))
    True
    """
    return Flow.ODOMETRY in aut.plugin.flows()


def planned_waypoints(aut) -> int:
    """The planner's ``K`` when the automaton's plug-in flows on ``Flow.PLANNED_PATH`` (its
    kernels then trace the planned path and take its ``K + 1`` waypoints as an input), else 0.

    >>> from ebvs_hybrid.hybrid.automaton import Automaton
    >>> from ebvs_hybrid.scenario.definition import load_scenario
    >>> sc = load_scenario("paper-5.1")
    >>> planned_waypoints(Automaton(sc, "predict-fov")), planned_waypoints(Automaton(sc, "predict"))
    (16, 0)
    """
    return fov_path.WAYPOINTS if Flow.PLANNED_PATH in aut.plugin.flows() else 0
