"""The names of the hybrid automaton: its modes, its strategies, how a run ends, and the
engines that run it.

- :class:`Mode` is the *flow* the automaton is in: ``ON`` (IBVS on the real image) or an OFF
  flow (the held command, predicted features, features from odometry). The engines and their
  backends know these flows; the set is closed.
- :class:`Strategy` names a plug-in of :mod:`ebvs_hybrid.hybrid.strategies` (which OFF flow it
  uses, what its reset does, its label and colour). The set is open: registering a plug-in
  adds a member, and the command line, figures, reports and sweeps follow.
- :class:`Outcome` is the reason a run ended (docs/design.md, *Outcomes*).
- :class:`Engine` names the two engines of :mod:`ebvs_hybrid.engines` (the dense-time arc and
  the frame loop); named here, below the scenario, which records the one it is meant for.

Example
-------
>>> Strategy("hold") is Strategy.HOLD, Strategy.HOLD.value
(True, 'hold')
>>> [s.value for s in Strategy][:3]
['ibvs', 'hold', 'predict']
"""

from __future__ import annotations

from enum import Enum

__all__ = ["Mode", "Strategy", "Outcome", "Engine"]


class Engine(str, Enum):
    CONTINUOUS = "continuous"
    SAMPLED = "sampled"


class Mode(str, Enum):
    ON = "ON"
    OFF_HOLD = "OFF_HOLD"
    OFF_PREDICT = "OFF_PREDICT"
    OFF_ODOMETRY = "OFF_ODOMETRY"


class Outcome(str, Enum):
    """How a run ends (docs/design.md, *Outcomes*)."""

    CONVERGED = "converged"
    LEFT_IMAGE = "feature_left_image"
    BEHIND_CAMERA = "point_behind_camera"
    JOINT_LIMIT = "joint_limit"
    SINGULARITY = "singularity"
    LOCAL_MINIMUM = "local_minimum"
    CAMERA_RETREAT = "camera_retreat"
    VVS_FAILURE = "vvs_failure"
    ZENO = "zeno"
    NON_FINITE = "non_finite_state"
    TIMEOUT = "timeout"


class _Open(type):
    """Iteration and membership over the registered names, like an Enum's class."""

    def __iter__(cls):
        return iter(tuple(cls._members.values()))

    def __len__(cls):
        return len(cls._members)

    def __contains__(cls, value):
        return str(value) in cls._members


class Strategy(str, metaclass=_Open):
    """A registered strategy's name. ``Strategy(name)`` returns the one interned member
    (so ``is`` compares), or raises ``ValueError`` for a name nobody registered, as an
    Enum does; ``Strategy.HOLD`` and friends are the built-ins."""

    _members: dict[str, Strategy] = {}

    def __new__(cls, value):
        member = cls._members.get(str(value)) if isinstance(value, str) else None
        if member is None:  # a ModelError is a ValueError: callers catching ValueError still do
            from ebvs_hybrid.errors import ModelError

            raise ModelError("strategy", value, "a registered strategy: " + ", ".join(cls._members))
        return member

    @classmethod
    def add(cls, value: str) -> Strategy:
        """Register ``value`` (idempotent) and return its member."""
        if value not in cls._members:
            member = str.__new__(cls, value)
            cls._members[value] = member
            setattr(cls, value.upper().replace("-", "_"), member)
        return cls._members[value]

    @property
    def value(self) -> str:
        return str.__str__(self)

    @property
    def name(self) -> str:
        return self.value.upper().replace("-", "_")

    def __repr__(self) -> str:
        return f"<Strategy.{self.name}: {self.value!r}>"

    def __str__(self) -> str:
        return self.value

    def __reduce__(self):
        return (Strategy, (self.value,))

    def __hash__(self) -> int:
        return str.__hash__(self)

    def __eq__(self, other) -> bool:
        return str.__eq__(self, other)


# The built-ins, in the order the command line and the reports list them.
for _name in ("ibvs", "hold", "predict", "odometry", "predict-fov", "periodic", "threshold", "self-triggered"):
    Strategy.add(_name)
