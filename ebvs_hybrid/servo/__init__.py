"""The servo layer: the IBVS law, virtual visual servoing, the feature prediction, the
uncertainty model and the plant (camera on the arm) that closes the loop.

Built on :mod:`ebvs_hybrid.model`; knows nothing of the hybrid automaton (docs/design.md)."""
