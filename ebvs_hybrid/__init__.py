"""ebvs-hybrid: event-based visual servoing with features' prediction as a hybrid automaton.

>>> import ebvs_hybrid
>>> r = ebvs_hybrid.simulate("paper-5.2", strategy="predict", engine="sampled")
>>> r.metrics["converged"]
True
"""

from ebvs_hybrid.engines import Engine
from ebvs_hybrid.engines.api import simulate
from ebvs_hybrid.engines.sampled.batch import simulate_batch
from ebvs_hybrid.errors import EbvsError, ModelError, VVSError
from ebvs_hybrid.hybrid.automaton import Mode, Outcome, Strategy
from ebvs_hybrid.scenario.definition import Scenario, load_scenario, scenario_names
from ebvs_hybrid.version import __version__

__all__ = [
    "simulate",
    "load_scenario",
    "scenario_names",
    "Scenario",
    "Mode",
    "Strategy",
    "Outcome",
    "Engine",
    "EbvsError",
    "ModelError",
    "VVSError",
    "simulate_batch",
    "__version__",
]
