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
   ``scenario.first_lock``; ``inf`` for a strategy whose regions never decide the mode).

A plug-in never integrates time and never decides when to switch: the automaton's detector
does, and the engines drive it.
"""

from __future__ import annotations

from dataclasses import dataclass

from ebvs_hybrid.hybrid.modes import Mode

__all__ = ["StrategyPlugin"]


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
