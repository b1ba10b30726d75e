import os

import matplotlib
import pytest
from hypothesis import settings

matplotlib.use("Agg")

# The kernels on CasADi's virtual machine unless a test is marked `compiled_c`. Every
# scenario variant a test builds folds its constants into a new kernel (a frame kernel, a
# flow library): compiling it costs 1-9 s at -O0 and it then serves a few short runs, which
# the VM runs about as fast. The guarantee is kept because there is one source, the traced
# SX function: the VM runs its instructions, the C compiler gets the same instructions
# (IEEE operations one by one, jit.runtime.cc_flags), and the tests marked `compiled_c`
# hold the two to the same bits (test_runtime, test_c_source, test_batch, test_fast_paths,
# test_flow_kernel) and run the C path end to end against the reference on the paper
# scenarios (the frame kernel's single runs and the batch's C column loop in test_backends
# and test_batch, the flow library's fused step in test_continuous_backends), and in the
# benchmark smoke. Also compiled: the sweeps whose worker processes would each trace the
# kernels again on the VM (test_executors, test_sweep_resume; the compiled ones are loaded
# from the shared cache) and the memory tests of the sweeps' C path. `EBVS_JIT=1 make test`
# runs the whole suite compiled.
os.environ.setdefault("EBVS_JIT", "0")
# The kernels that are compiled, at -O0: ~4x faster to build than -O2, the same bits
# (jit.runtime.cc_flags; test_runtime holds both levels to it).
os.environ.setdefault("EBVS_CC_OPT", "-O0")

settings.register_profile("ci", max_examples=30, deadline=None)
settings.load_profile("ci")


def pytest_configure(config):
    config.addinivalue_line("markers", "compiled_c: the test runs the kernels compiled by the C compiler (EBVS_JIT=1)")
    config.addinivalue_line("markers", "xdist_group(name): the tests one worker runs together (also without xdist)")


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Under ``--dist loadgroup`` (make test) the tests go to the workers one by one, except
    that the tests of a file that share a module-scoped fixture (the reproduce report, a
    batch) form one group, which one worker runs, so that the fixture is built once. (Before
    xdist's own hook, which reads the groups.)"""
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        defs = info.name2fixturedefs.values() if info is not None else ()
        if any(d[-1].scope in ("module", "class", "package") for d in defs if d):
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::")[0]))


@pytest.fixture(autouse=True)
def _compiled_c(request, monkeypatch):
    """EBVS_JIT=1 for a test marked ``compiled_c`` (the kernel caches of the process key on
    it: jit.runtime.jit_enabled). Without a C compiler these run on the VM, as before."""
    if request.node.get_closest_marker("compiled_c") is not None:
        monkeypatch.setenv("EBVS_JIT", "1")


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
    mp.setenv("EBVS_JIT", "1")
    try:
        f = every_op_function()
        ext, loop = compile_function(f)
    finally:
        mp.undo()
    if ext is None or loop is None:
        pytest.skip("no C compiler")
    return f, ext, loop
