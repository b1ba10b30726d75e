"""The strategies: what the controller does while every feature is in OFF.

Each is one plug-in object (the contract: :mod:`ebvs_hybrid.hybrid.strategies.base`) in
:data:`REGISTRY`; adding one is one file and one :func:`register` line below (or a call
from user code). The command line's choices and help, the figures' colours and legends,
the reports and the sweeps read the registry.

Example
-------
>>> plugin("hold").off_mode
<Mode.OFF_HOLD: 'OFF_HOLD'>
>>> [p.name for p in plugins()]
['ibvs', 'hold', 'predict', 'odometry', 'predict-fov', 'periodic', 'threshold', 'self-triggered']
"""

from __future__ import annotations

from ebvs_hybrid.hybrid.modes import Strategy
from ebvs_hybrid.hybrid.strategies.base import StrategyPlugin

__all__ = ["REGISTRY", "register", "plugin", "plugins", "predicting_modes", "StrategyPlugin"]

REGISTRY: dict[str, StrategyPlugin] = {}


def register(p: StrategyPlugin) -> StrategyPlugin:
    """Add a plug-in (its name becomes a :class:`~ebvs_hybrid.hybrid.modes.Strategy`)."""
    REGISTRY[p.name] = p
    Strategy.add(p.name)
    return p


def plugin(name) -> StrategyPlugin:
    """The plug-in registered under ``name`` (a string or a Strategy)."""
    return REGISTRY[str(Strategy(name))]


def predicting_modes() -> tuple[str, ...]:
    """The names of the OFF modes in which some strategy's law runs on predicted features."""
    return tuple(dict.fromkeys(p.off_mode.value for p in REGISTRY.values() if p.predicts and p.off_mode is not None))


def plugins() -> list[StrategyPlugin]:
    """Every registered plug-in, in registration order."""
    return list(REGISTRY.values())


from ebvs_hybrid.hybrid.strategies.hold import HOLD  # noqa: E402 - the built-ins register below
from ebvs_hybrid.hybrid.strategies.ibvs import IBVS  # noqa: E402
from ebvs_hybrid.hybrid.strategies.odometry import ODOMETRY  # noqa: E402
from ebvs_hybrid.hybrid.strategies.predict import PREDICT  # noqa: E402
from ebvs_hybrid.hybrid.strategies.predict_fov import PREDICT_FOV  # noqa: E402
from ebvs_hybrid.hybrid.strategies.triggered import PERIODIC, SELF_TRIGGERED, THRESHOLD  # noqa: E402

register(IBVS)
register(HOLD)
register(PREDICT)
register(ODOMETRY)
register(PREDICT_FOV)
register(PERIODIC)
register(THRESHOLD)
register(SELF_TRIGGERED)
