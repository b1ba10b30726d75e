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

from ebvs_hybrid.hybrid.strategies.base import Flow, StrategyPlugin
from ebvs_hybrid.hybrid.strategies.hold import HOLD
from ebvs_hybrid.hybrid.strategies.ibvs import IBVS
from ebvs_hybrid.hybrid.strategies.odometry import ODOMETRY
from ebvs_hybrid.hybrid.strategies.predict import PREDICT
from ebvs_hybrid.hybrid.strategies.predict_fov import PREDICT_FOV
from ebvs_hybrid.hybrid.strategies.registry import REGISTRY, plugin, plugins, predicting_modes, register
from ebvs_hybrid.hybrid.strategies.triggered import PERIODIC, SELF_TRIGGERED, THRESHOLD

register(IBVS)
register(HOLD)
register(PREDICT)
register(ODOMETRY)
register(PREDICT_FOV)
register(PERIODIC)
register(THRESHOLD)
register(SELF_TRIGGERED)

__all__ = ["REGISTRY", "register", "plugin", "plugins", "predicting_modes", "StrategyPlugin", "Flow"]
