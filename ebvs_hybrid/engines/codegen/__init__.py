"""The engines' kernels, written once as scalar code and compiled with :mod:`ebvs_hybrid.jit`:
the sampled engine's frame kernel, the continuous engine's flow kernel and its library, and the
certified scan's per-step tests."""
