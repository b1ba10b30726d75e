"""The trigger rules of event-triggered control as strategies: ``periodic``, ``threshold``,
``self-triggered`` (the rules and their sources: :mod:`ebvs_hybrid.hybrid.triggers`).

Where the paper's strategies switch on the *regions* of the image (an OFF mode while every
feature is in OFF), these switch on a *clock of image instants*: at an image the mode is ON
(IBVS on the real features, eq. 1, one image processed), between images ``OFF_HOLD`` holds
the camera twist of the last image (a zero-order hold; ``control.hold_frame`` is not read).
The region detector never decides their mode (it is locked for the whole run: the
crossings and events of the regions are still logged, as for ``ibvs``); the switches at the
image instants are the sampler's and do not advance the jump counter ``j`` (they are at most
one per frame, so they cannot accumulate).

Parameters come from the scenario: ``control.image_every`` (``periodic``), ``control.sigma``
and ``control.trigger_safety`` (``threshold``, ``self-triggered``). Their flows are ON and the
held camera twist (``Flow.HELD_TWIST``), which the kernels have: both engines run them on
every backend (the drivers own the image clock), ``backend="auto"`` on the compiled one.

Example
-------
>>> from ebvs_hybrid.scenario.definition import load_scenario
>>> from ebvs_hybrid.hybrid.automaton import Automaton
>>> aut = Automaton(load_scenario("paper-5.1").replace(image_every=3), "periodic")
>>> aut.plugin.rule(aut.scenario)
Periodic(m=3)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ebvs_hybrid.hybrid.modes import Mode
from ebvs_hybrid.hybrid.strategies.base import StrategyPlugin
from ebvs_hybrid.hybrid.triggers import Periodic, Sampler, SelfTriggered, Threshold, TriggerRule

__all__ = ["TriggerPlugin", "PERIODIC", "THRESHOLD", "SELF_TRIGGERED"]


@dataclass(frozen=True)
class TriggerPlugin(StrategyPlugin):
    """A strategy whose images come from a trigger rule; between images the command is held."""

    kind: str = "periodic"

    def rule(self, scenario) -> TriggerRule:
        """The rule with the scenario's parameters."""
        if self.kind == "periodic":
            return Periodic(int(scenario.image_every))
        if self.kind == "threshold":
            return Threshold(float(scenario.sigma))
        return SelfTriggered(float(scenario.sigma), float(scenario.trigger_safety))

    def sampler(self, aut) -> Sampler:
        return Sampler(self.rule(aut.scenario), aut.scenario.s_star)

    def detector_lock(self, scenario) -> float:
        return math.inf  # the regions never decide the mode

    def enter(self, aut, d, t, resumed):
        # the held command is the camera twist of the last image (v_hold unset: held_twist is v_last)
        return d.replace(mode=self.off_mode, t_entry=t, v_hold=None)


PERIODIC = TriggerPlugin(
    "periodic",
    Mode.OFF_HOLD,
    "periodic IBVS (every m-th frame)",
    "tab:green",
    "-",
    help="IBVS on every m-th frame (--image-every), the command held in between",
    marker="X",
    kind="periodic",
)
THRESHOLD = TriggerPlugin(
    "threshold",
    Mode.OFF_HOLD,
    "event-triggered, |s - s_k| >= σ|s - s*|",
    "tab:red",
    "--",
    help="a new image when |s - s_k| >= sigma |s - s*| (--sigma; Tabuada 2007), checked each frame",
    marker="P",
    kind="threshold",
)
SELF_TRIGGERED = TriggerPlugin(
    "self-triggered",
    Mode.OFF_HOLD,
    "self-triggered (next image from this one)",
    "tab:pink",
    ":",
    help="the next image time computed at each image from a bound on |s - s_k| (--sigma)",
    marker="*",
    kind="self-triggered",
)
