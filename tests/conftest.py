import os

import matplotlib
import pytest
from hypothesis import settings

matplotlib.use("Agg")

# The kernels compiled at -O0: ~4x faster to build than -O2, the same bits
# (jit.runtime.cc_flags; test_runtime holds both levels to it). A cold run of the suite
# spends most of its time compiling a few dozen kernels, each used for a few short runs.
os.environ.setdefault("EBVS_CC_OPT", "-O0")

settings.register_profile("ci", max_examples=30, deadline=None)
settings.load_profile("ci")


@pytest.fixture(scope="session")
def paper51():
    from ebvs_hybrid import load_scenario

    return load_scenario("paper-5.1")


@pytest.fixture(scope="session")
def paper52():
    from ebvs_hybrid import load_scenario

    return load_scenario("paper-5.2")


@pytest.fixture(scope="session")
def paper_runs():
    """Every paper scenario × strategy × engine, run once per test session."""
    import ebvs_hybrid

    return {
        (sc, st, en): ebvs_hybrid.simulate(sc, strategy=st, engine=en)
        for sc in ("paper-5.1", "paper-5.2")
        for st in ("ibvs", "hold", "predict")
        for en in ("continuous", "sampled")
    }


@pytest.fixture(scope="session")
def every_op_compiled(tmp_path_factory):
    """``(function, external, ColumnLoop)`` of tests/helpers.every_op_function, compiled
    into a fresh cache (skips when there is no C compiler)."""
    from helpers import every_op_function

    from ebvs_hybrid.jit.runtime import compile_function

    mp = pytest.MonkeyPatch()
    mp.setenv("EBVS_KERNEL_CACHE", str(tmp_path_factory.mktemp("kernels")))
    try:
        f = every_op_function()
        ext, loop = compile_function(f)
    finally:
        mp.undo()
    if ext is None or loop is None:
        pytest.skip("no C compiler")
    return f, ext, loop
