"""The registry of strategy plug-ins (hybrid/strategies/registry.py): register, plugin,
plugins, predicting_modes; names nobody registered are a one-line EbvsError."""

from __future__ import annotations

import pickle
from dataclasses import dataclass

import pytest

from ebvs_hybrid.errors import EbvsError, ModelError
from ebvs_hybrid.hybrid.modes import Mode, Strategy
from ebvs_hybrid.hybrid.strategies import REGISTRY, StrategyPlugin, plugin, plugins, predicting_modes, register


@dataclass(frozen=True)
class Peek(StrategyPlugin):
    """A toy plug-in whose law would run on predicted features in OFF_HOLD (never run here)."""


@pytest.fixture
def peek():
    p = register(Peek("peek-toy", Mode.OFF_HOLD, "a toy", "tab:gray", predicts=True, help="a toy"))
    yield p
    REGISTRY.pop("peek-toy")
    Strategy._members.pop("peek-toy")
    delattr(Strategy, "PEEK_TOY")


def test_builtins_are_registered_in_order():
    assert [p.name for p in plugins()][:5] == ["ibvs", "hold", "predict", "odometry", "predict-fov"]
    assert plugin("hold").off_mode is Mode.OFF_HOLD and plugin(Strategy.IBVS).off_mode is None
    assert Strategy("predict") is Strategy.PREDICT and "odometry" in Strategy
    # the predicting OFF modes: those of the built-ins whose law runs on predicted features
    want = {p.off_mode.value for p in plugins() if p.predicts and p.off_mode is not None}
    assert set(predicting_modes()) == want and len(predicting_modes()) == len(want)
    assert Mode.OFF_PREDICT.value in want and Mode.OFF_HOLD.value not in want


def test_a_registered_toy_is_found_and_its_strategy_interned(peek):
    assert register(peek) is peek and plugins()[-1] is peek  # registering again changes nothing
    assert plugin("peek-toy") is peek and plugin(Strategy("peek-toy")) is peek
    s = Strategy("peek-toy")
    assert s is Strategy.PEEK_TOY and s == "peek-toy" and str(s) == "peek-toy"
    assert pickle.loads(pickle.dumps(s)) is s
    assert predicting_modes()[-1] == Mode.OFF_HOLD.value  # no built-in predicts in OFF_HOLD
    assert len(set(predicting_modes())) == len(predicting_modes())  # each mode once


def test_unregistered_names_are_a_one_line_error():
    for name in ("nonsense", "", "HOLD", 3):
        with pytest.raises(EbvsError) as info:
            plugin(name)
        assert isinstance(info.value, ModelError) and info.value.field == "strategy"
        msg = str(info.value)
        assert "\n" not in msg and msg.startswith("strategy: got ") and "allowed: a registered strategy: ibvs" in msg
    with pytest.raises(ValueError):  # as an Enum does
        Strategy("nonsense")
