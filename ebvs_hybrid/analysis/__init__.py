"""Analyses over runs: metrics, the linearised ON loop, data load, Monte Carlo sweeps and
their perturbations, STL specifications, certificates and falsification."""
