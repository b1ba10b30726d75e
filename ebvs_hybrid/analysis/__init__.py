"""Analyses over runs: the linearised ON loop, data load, Monte Carlo sweeps, STL monitoring
of a run, certificates, falsification and the trigger-rule comparison."""
