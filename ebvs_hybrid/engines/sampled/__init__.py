"""The sampled engine: the per-frame loop of a real frame camera, for one run or for arrays
of runs, on interchangeable backends (docs/engines.md, "`sampled`: the real frame loop")."""
