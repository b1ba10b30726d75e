"""What a strategy is: the contract of a plug-in (docs/extending.md shows a worked example).

A strategy says what the controller does while every feature is in OFF. It is one object,
registered once (:func:`ebvs_hybrid.hybrid.strategies.register`), with:

1. ``name``: the name on the command line, in scenario files and in sweep rows;
2. ``off_mode``: the OFF flow it uses (:class:`~ebvs_hybrid.hybrid.modes.Mode`), or ``None`` for
   a controller that is always ON (events are still counted);
3. ``enter(aut, d, t, resumed)``: the reset map into ``off_mode`` at time ``t``, from the
   discrete state ``d`` whose ``last_uv``, ``last_q``, ``last_t`` and ``v_last`` describe the
   last processed image and its command; ``resumed`` is true after an ON visit of zero
   length (no image was processed: the OFF flow should carry on as if it had not happened);
   it returns the new state with ``mode = off_mode`` and ``t_entry = t``;
4. ``view(aut, d, t, obs)``: the features ``s`` (2, N) and depths ``Z`` (N,) that the IBVS
   law works on in ``off_mode`` at time ``t`` (``obs`` the true state, for the joint
   readings), or ``None`` when no law runs and ``aut.held_twist`` is the command;
5. ``label``, ``colour``, ``linestyle``, ``marker``, ``help``: how figures, legends,
   reports and ``--help`` show it (one style per strategy everywhere);
6. ``predicts``: the law runs on predicted features (the prediction error is reported);
7. ``sampler(aut)``: ``None`` (the default: an image at every ON frame), or a
   :class:`~ebvs_hybrid.hybrid.triggers.Sampler` that says at which frames an image is
   processed (the trigger rules of :mod:`ebvs_hybrid.hybrid.strategies.triggered`: the
   engines switch to ON at those frames and to ``off_mode`` at the others), with
   ``detector_lock(scenario)`` the first lock of the region detector (default
   ``scenario.first_lock``; ``inf`` for a strategy whose regions never decide the mode);
8. ``off_flow``: what computes the twist in ``off_mode``, as a :class:`Flow` the compiled
   kernels may have (:meth:`StrategyPlugin.flows`). Not given, it follows from the plug-in:
   an ``OFF_HOLD`` plug-in without a ``view`` of its own flows on the automaton's held twist
   (``Flow.HELD_TWIST``: ``Automaton.held_twist`` of the state its reset left, ``v_last`` or
   the base-frame ``v_hold``), any other on its own view (``Flow.OWN_VIEW``, which only the
   reference backends evaluate). ``predict`` declares ``Flow.STRAIGHT_PATH`` (its view is
   the straight-path predictor of ``Automaton.straight_predictor``), ``odometry``
   ``Flow.ODOMETRY`` (its view is :func:`~ebvs_hybrid.servo.odometry.odometry_points` of the
   estimate ``d.wMo_est`` its reset leaves), ``predict-fov`` ``Flow.PLANNED_PATH`` (its
   predictor a :class:`~ebvs_hybrid.servo.fov_prediction.FovPredictor`, the path of
   :func:`~ebvs_hybrid.servo.fov_path.planned_path_pose`).

The compiled backends of both engines cover a plug-in whose flows the kernels have, whatever
its reset, sampler or detector lock: the drivers apply those for every backend (the resets
through ``Automaton.enter``, the image clock through the sampler) and give the kernel the
state they leave.

A plug-in never integrates time and never decides when to switch: the automaton's detector
does, and the engines drive it.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.hybrid.modes import Mode

__all__ = ["StrategyPlugin", "Flow"]


class Flow(str, Enum):
    """What computes a mode's camera twist (the kernels of the compiled backends have some).

    >>> from ebvs_hybrid.hybrid.strategies import plugin
    >>> sorted(f.value for f in plugin("periodic").flows())
    ['held-twist', 'ibvs']
    """

    IBVS = "ibvs"  # ON: the law on the measured image (eq. 1); every plug-in's
    HELD_TWIST = "held-twist"  # OFF_HOLD: Automaton.held_twist (v_last, or the base-frame v_hold)
    STRAIGHT_PATH = "straight-path"  # OFF_PREDICT: the law on d.predictor, Automaton.straight_predictor's
    ODOMETRY = "odometry"  # OFF_ODOMETRY: the law on servo.odometry's prediction from d.wMo_est and the joints
    PLANNED_PATH = "planned-path"  # OFF_PREDICT: the law on d.predictor, a FovPredictor (servo.fov_path's path)
    OWN_VIEW = "own-view"  # the plug-in's own view: the reference backends only


_FLOW_MODE = {
    Flow.HELD_TWIST: Mode.OFF_HOLD,
    Flow.STRAIGHT_PATH: Mode.OFF_PREDICT,
    Flow.PLANNED_PATH: Mode.OFF_PREDICT,
    Flow.ODOMETRY: Mode.OFF_ODOMETRY,
}  # the mode a flow is of


@dataclass(frozen=True)
class StrategyPlugin:
    name: str
    off_mode: Mode | None
    label: str
    colour: str
    linestyle: str = "-"
    help: str = ""
    marker: str = "o"
    predicts: bool = False
    off_flow: Flow | None = None

    def __post_init__(self):
        if self.off_flow is None or self.off_flow is Flow.OWN_VIEW or _FLOW_MODE.get(self.off_flow) is self.off_mode:
            return
        mode = getattr(self.off_mode, "value", self.off_mode)
        ok = [f.value for f, m in _FLOW_MODE.items() if m is self.off_mode] + [Flow.OWN_VIEW.value]
        raise ModelError(
            "off_flow", getattr(self.off_flow, "value", self.off_flow), f"for off_mode {mode}: {', '.join(ok)}"
        )

    def flows(self) -> frozenset[Flow]:
        """The flows of the plug-in's modes: ON's, and ``off_flow`` (or what follows from the
        plug-in, the module docstring) for ``off_mode``."""
        if self.off_mode is None:
            return frozenset({Flow.IBVS})
        off = self.off_flow
        if off is None:
            own_view = type(self).view is not StrategyPlugin.view
            off = Flow.HELD_TWIST if self.off_mode is Mode.OFF_HOLD and not own_view else Flow.OWN_VIEW
        return frozenset({Flow.IBVS, off})

    def enter(self, aut, d, t: float, resumed: bool):
        """The reset into ``off_mode`` (default: nothing but the mode and its entry time)."""
        return d.replace(mode=self.off_mode, t_entry=t)

    def view(self, aut, d, t: float, obs):
        """The features and depths the law uses in ``off_mode`` (default: none, hold)."""
        return None

    def sampler(self, aut):
        """The run's image clock (default None: the regions decide, an image at every ON frame)."""
        return None

    def detector_lock(self, scenario) -> float:
        """How long the first image locks the region detector (default the scenario's first lock)."""
        return scenario.first_lock
