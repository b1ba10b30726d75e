"""Code generation for the engines: CasADi expressions compiled to C (:mod:`.casadi_jit`),
the sampled engine's frame kernel, the continuous engine's flow kernel and the certified
scan's per-step tests."""
