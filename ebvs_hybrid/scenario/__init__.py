"""A scenario: the robot, camera, target, regions and every setting of a run, declared once
(:mod:`~ebvs_hybrid.scenario.fields`) and read from TOML (:mod:`~ebvs_hybrid.scenario.definition`);
the STL grammar of its specifications (:mod:`~ebvs_hybrid.scenario.spec_grammar`) and its
perturbed starts (:mod:`~ebvs_hybrid.scenario.perturbation`).

>>> from ebvs_hybrid.scenario import load_scenario
>>> load_scenario("paper-5.1").strategy
'hold'
"""

from ebvs_hybrid.scenario.definition import Scenario, load_scenario, scenario_names

__all__ = ["Scenario", "load_scenario", "scenario_names"]
