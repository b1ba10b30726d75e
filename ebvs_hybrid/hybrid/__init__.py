"""The hybrid automaton: modes and strategies, image regions and their guards, the jump
rules, the automaton's flow and jump maps, the record of a run (the hybrid arc) and its metrics.

Knows nothing of solve_ivp or of the frame loop: the engines drive it (docs/engines.md)."""
