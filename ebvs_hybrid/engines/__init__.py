"""Engines that run the hybrid automaton: ``continuous`` (solve_ivp with the guards as
events) and ``sampled`` (the frame loop). Their names, :class:`Engine`, are defined with the
automaton's other names (:mod:`ebvs_hybrid.hybrid.modes`), where the scenario can read them."""

from ebvs_hybrid.hybrid.modes import Engine

__all__ = ["Engine"]
