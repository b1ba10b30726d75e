"""The registry of strategy plug-ins: :func:`register`, :func:`plugin`, :func:`plugins`."""

from __future__ import annotations

from ebvs_hybrid.hybrid.modes import Strategy
from ebvs_hybrid.hybrid.strategies.base import StrategyPlugin

__all__ = ["REGISTRY", "register", "plugin", "plugins", "predicting_modes"]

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
