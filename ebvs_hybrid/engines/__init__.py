"""Engines that run the hybrid automaton: ``continuous`` (solve_ivp with the guards as
events) and ``sampled`` (the frame loop)."""

from enum import Enum


class Engine(str, Enum):
    CONTINUOUS = "continuous"
    SAMPLED = "sampled"


__all__ = ["Engine"]
