"""Fuzzing the boundary: the scenario loader and the command line (issue 5).

Properties:

- ``Scenario.from_dict`` / ``load_scenario`` return a :class:`Scenario` or raise
  :class:`EbvsError` (one line naming the field), never any other exception, for scenario
  tables derived from the valid paper-5.1 export with fields deleted, added, retyped, NaN /
  inf / huge numbers, wrong list lengths and nested garbage; for random bytes (binary,
  empty, invalid UTF-8) and for randomly edited TOML text.
- A scenario that loads also simulates (both engines, a clamped ``t_max``) to an outcome.
- ``ebvs_hybrid.cli.main.main(argv)`` returns 0 or 2 and never raises; on 2 it prints exactly one
  line on stderr, starting with ``ebvs: error: ``.

Nothing may hang: the simulations inside the CLI fuzz are capped (``ebvs_hybrid.simulate``
runs every scenario with ``t_max <= 0.2`` s, a sweep runs in-process on such a clamped
scenario, ``demo`` and ``reproduce`` only validate their arguments, a ``--scheduler`` never
connects).
"""

from __future__ import annotations

import contextlib
import copy
import io
import math
import os
import tempfile
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import ebvs_hybrid
from ebvs_hybrid import EbvsError, ModelError, Outcome, Scenario, load_scenario
from ebvs_hybrid.cli import main as cli
from ebvs_hybrid.cli.args import out_dir

BASE = load_scenario("paper-5.1").to_dict()
# Every optional table present: the moving-target export with noise, calibration errors,
# smoothing and an adaptive gain.
EXTENDED = load_scenario("moving-target").to_dict() | {
    "uncertainty": {
        "pixel_noise_px": 0.5,
        "noise_seed": 3,
        "focal_error": 0.02,
        "depth_error": 0.1,
        "emc_translation_error_m": [0.001, 0.0, 0.0],
        "emc_rpy_error_deg": [0.5, 0.0, 0.0],
    },
    "switching": {"smooth_mu_per_s": 5.0, "adaptive_gain": {"lambda_0": 0.3, "lambda_inf": 0.1, "slope_0": 0.05}},
}
OUTCOMES = {o.value for o in Outcome}
# EBVS_FUZZ_SCALE=10 multiplies the number of examples (a longer local fuzzing session).
_SCALE = max(1, int(os.environ.get("EBVS_FUZZ_SCALE", "1")))
LOADER = settings(max_examples=100 * _SCALE, deadline=None, suppress_health_check=[HealthCheck.too_slow])
CLI = settings(max_examples=30 * _SCALE, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# ----------------------------------------------------------------------------- values
def _paths(d, prefix=()):
    """Every key path of a nested table, tables included."""
    out = []
    for k, v in d.items():
        out.append(prefix + (k,))
        if isinstance(v, dict):
            out.extend(_paths(v, prefix + (k,)))
    return out


numbers = st.one_of(
    st.integers(min_value=-(10**30), max_value=10**30),
    st.sampled_from([0, -1, 1, 2**63, -(2**63), 10**400, -(10**400), 10**4000]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -0.0, 1e-300]),
)
scalars = st.one_of(
    numbers,
    st.booleans(),
    st.text(max_size=12),
    st.sampled_from(["", "pa10", "hold", "predict", "ibvs", "current", "mean", "webcam-640x480", "\n", "a\x00b"]),
)
garbage = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=9), st.dictionaries(st.text(max_size=6), inner, max_size=4)),
    max_leaves=12,
)


def _get(d, path):
    for k in path[:-1]:
        d = d[k]
    return d


@st.composite
def mutated_tables(draw):
    """The paper-5.1 table (or the extended one) with one to four mutations."""
    d = copy.deepcopy(draw(st.sampled_from([BASE, EXTENDED])))
    for _ in range(draw(st.integers(1, 4))):
        paths = _paths(d)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = _get(d, path)
        if not isinstance(parent, dict) or path[-1] not in parent:
            continue
        key, old = path[-1], parent[path[-1]]
        action = draw(st.sampled_from(["delete", "retype", "number", "length", "add", "nan_in_list", "scale"]))
        if action == "delete":
            del parent[key]
        elif action == "retype":
            parent[key] = draw(garbage)
        elif action == "number":
            parent[key] = draw(numbers)
        elif action == "length" and isinstance(old, list):
            n = draw(st.integers(0, 12))
            parent[key] = (old * 3)[:n] if old else [draw(numbers) for _ in range(n)]
        elif action == "nan_in_list" and isinstance(old, list) and old:
            i = draw(st.integers(0, len(old) - 1))
            parent[key] = old[:i] + [draw(numbers)] + old[i + 1 :]
        elif action == "scale" and isinstance(old, (int, float)) and not isinstance(old, bool):
            factor = draw(st.sampled_from([-1, 0, 0.5, 2, 10, 1e6, 1e-6]))
            parent[key] = old * factor if isinstance(factor, int) or abs(old) < 1e300 else old * 2
        elif action == "add":
            target = parent[key] if isinstance(old, dict) else parent
            target[draw(st.text(min_size=1, max_size=8))] = draw(garbage)
    return d


def _check_error(exc: BaseException):
    assert isinstance(exc, EbvsError), f"{type(exc).__name__}: {exc}"
    msg = str(exc)
    assert msg and len(msg.splitlines()) == 1, repr(msg)


def _load_or_error(fn, *args):
    try:
        sc = fn(*args)
    except EbvsError as exc:
        _check_error(exc)
        return None
    assert isinstance(sc, Scenario)
    return sc


def _short(sc: Scenario, t_max: float = 0.2) -> Scenario:
    """The scenario with its horizon capped (and the dwell / step bound that depend on it)."""
    t = min(sc.t_max, t_max)
    ch = {"t_max": t}
    if sc.min_dwell is not None:
        ch["min_dwell"] = min(sc.min_dwell, t)
    if sc.max_step is not None:
        ch["max_step"] = max(min(sc.max_step, t), min(1e-3, t))
    return sc.replace(**ch)


# ----------------------------------------------------------------------------- loader
@LOADER
@given(mutated_tables())
def test_from_dict_returns_a_scenario_or_raises_ebvs_error(d):
    sc = _load_or_error(Scenario.from_dict, d)
    event("accepted" if sc is not None else "rejected")
    if sc is None:
        return
    # What loads also runs, to an outcome, on both engines (horizon capped: nothing hangs).
    try:
        short = _short(sc, 0.12)
    except EbvsError as exc:  # e.g. a frame period longer than the cap
        _check_error(exc)
        return
    for engine in ("sampled", "continuous"):
        try:
            r = ebvs_hybrid.simulate(short, engine=engine)
        except ModelError as exc:
            # The one refusal by design: a delay (or processing time) with a strategy that has
            # no image clock on the continuous engine (engines/continuous/image_clock.py; the
            # sampled engine runs it, above). Found by hypothesis: paper-5.1, hold, delay_s = 1.
            assert engine == "continuous" and exc.field == "timing.delay_s", exc
            _check_error(exc)
            continue
        assert r.outcome in OUTCOMES
        assert r.metrics["t_final"] <= short.t_max + short.frame_period + 1e-9


@LOADER
@given(mutated_tables())
def test_load_scenario_of_a_toml_file_returns_a_scenario_or_raises_ebvs_error(d):
    try:
        text = tomli_w.dumps(d)
    except Exception:  # not every mutated table has a TOML form (e.g. an int of 4000 digits)
        return
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "s.toml"
        p.write_text(text, encoding="utf-8")
        _load_or_error(load_scenario, p)
        _load_or_error(load_scenario, str(p))


@LOADER
@given(
    st.one_of(
        st.binary(max_size=300),
        st.just(b""),
        st.sampled_from(
            [
                b"\xff\xfe\x00",
                b"\x80abc",
                b"name = '\xc3\x28'",
                b"a = " + b"[" * 3000,
                b"a = {" * 1500,
                b"x = " + b"9" * 5000,
                b"\x00" * 64,
                b"[target]\n[target]\n",
                b"name = 1979-05-27",
            ]
        ),
    )
)
def test_load_scenario_of_random_bytes(data):
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "s.toml"
        p.write_bytes(data)
        _load_or_error(load_scenario, p)


EXPORT = tomli_w.dumps(BASE)


@LOADER
@given(
    st.lists(st.tuples(st.integers(0, len(EXPORT)), st.integers(0, 40), st.text(max_size=6)), min_size=1, max_size=4)
)
def test_load_scenario_of_edited_toml_text(edits):
    """Random splices into the exported text: mostly still TOML, often no longer a scenario."""
    text = EXPORT
    for pos, cut, insert in edits:
        pos = min(pos, len(text))
        text = text[:pos] + insert + text[pos + cut :]
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "s.toml"
        p.write_bytes(text.encode("utf-8", "surrogatepass"))
        _load_or_error(load_scenario, p)


@pytest.mark.parametrize("value", [None, 3, "paper-9", "", ".", "/", "x" * 5000, "a\x00b.toml", "/nonexistent/s.toml"])
def test_load_scenario_of_odd_names(value):
    _load_or_error(load_scenario, value)


# ---------------------------------------------------------------------------- the CLI
@pytest.fixture(scope="module")
def cli_files(tmp_path_factory):
    """A small valid scenario file, a broken one, and a tiny sweep file."""
    d = tmp_path_factory.mktemp("fuzzfiles")
    small = copy.deepcopy(BASE)
    small["termination"]["t_max_s"] = 0.2
    (d / "small.toml").write_text(tomli_w.dumps(small))
    (d / "broken.toml").write_bytes(b"name = [\xff")
    from ebvs_hybrid.analysis.sweep import write_results

    row = dict.fromkeys(["n_events", "off_intervals", "images_processed"], 1)
    row.update(
        run=0,
        strategy="hold",
        converged=True,
        outcome="converged",
        t_converge=1.0,
        final_error_px=0.1,
        min_border_margin_px=10.0,
        min_inter_event_time=math.nan,
        dq_norm_deg=0.0,
    )
    row.update({f"dq{i}_deg": 0.0 for i in range(1, 8)})
    write_results([row], d / "rows.csv")
    return d


# Value pools: (mostly valid, invalid); a value is drawn from the first four times in five.
SCENARIOS = (
    ["paper-5.1", "paper-5.2", "zeno-edge", "{d}/small.toml"],
    ["{d}/broken.toml", "paper-9", "/nonexistent/x.toml", "{d}"],
)
NUMBERS = (["0", "1", "0.5", "2", "3.7"], ["-1", "nan", "inf", "-inf", "1e400", "x", ""])
STRATEGY = (["hold", "predict", "ibvs"], ["teleport", "HOLD"])
ENGINE = (["sampled", "continuous"], ["quantum"])
# For each command: positional pools, then {flag: pool, or None for a switch}.
COMMANDS = {
    "scenarios": ([], {"--json": None}),
    "scenario": ([(["export"], ["import"]), (["paper-5.1", "paper-5.2"], ["paper-9", ""])], {}),
    "simulate": (
        [SCENARIOS],
        {
            "--strategy": STRATEGY,
            "--engine": ENGINE,
            "--min-dwell": NUMBERS,
            "--hysteresis": NUMBERS,
            "--json": None,
            "--out": (["out", "a/b/c"], ["{d}/rows.csv", "", "a\x00b"]),
        },
    ),
    "linear": ([SCENARIOS], {"--engine": ENGINE, "--strategy": STRATEGY, "--json": None}),
    "sweep": (
        [SCENARIOS],
        {
            "--n": (["1", "2", "10000000"], ["0", "-3", "2.5", "x"]),
            "--seed": (["0", "7"], ["-1", "x"]),
            "--strategies": (["hold", "ibvs,predict"], ["hold,hold", "", "teleport"]),
            "--out": (["out.csv", "out.parquet", "sub/out.csv"], ["out.xlsx", "{d}"]),
            "--scale": NUMBERS,
            "--engine": ENGINE,
            "--workers": (["1", "2"], ["0", "x"]),
            "--scheduler": ([], ["tcp://127.0.0.1:1", "not an address"]),
            "--resume": None,
        },
    ),
    "report": (
        [(["{d}/rows.csv"], ["{d}/broken.toml", "missing.csv", "{d}"])],
        {"--out": (["rep.html"], ["rep.txt", "{d}"])},
    ),
    "demo": ([], {}),
    "reproduce": ([], {"--out": (["rep"], ["{d}/rows.csv"]), "--engine": ENGINE}),
    "frobnicate": ([], {}),
}
REQUIRED = {"sweep": ["--n", "--out"], "report": ["--out"]}
JUNK = st.one_of(
    st.sampled_from(["--help", "-h", "--", "-", "--json", "--bogus", "\n", "é", "x" * 300, "a\x00b"]),
    st.text(max_size=8),
)


def _chance(draw, k: int) -> bool:
    """True with probability about (k-1)/k (hypothesis' integers favour the ends)."""
    return draw(st.sampled_from([True] * (k - 1) + [False]))


def _value(draw, pool):
    good, bad = pool
    return draw(st.sampled_from(good if good and _chance(draw, 5) else bad))


@st.composite
def argvs(draw):
    """Mostly well-formed command lines (so the commands really run), with junk mixed in."""
    cmd = draw(st.sampled_from(sorted(COMMANDS)))
    positional, flags = COMMANDS[cmd]
    argv = [cmd] + [_value(draw, pool) for pool in positional if _chance(draw, 20)]
    chosen = draw(st.lists(st.sampled_from(sorted(flags)), unique=True, max_size=3)) if flags else []
    chosen += [f for f in REQUIRED.get(cmd, []) if f not in chosen and _chance(draw, 10)]
    for flag in chosen:
        argv.append(flag)
        if flags[flag] is not None and _chance(draw, 20):
            argv.append(_value(draw, flags[flag]))
    if not _chance(draw, 4):
        for _ in range(draw(st.integers(1, 2))):
            argv.insert(draw(st.integers(0, len(argv))), draw(JUNK))
    return argv


def _argv(tokens, d):
    return [t.replace("{d}", str(d)) for t in tokens]


@contextlib.contextmanager
def _capped(mp: pytest.MonkeyPatch):
    """Cap every simulation the CLI can start (see the module docstring)."""
    import ebvs_hybrid.analysis.sweep as sweep_mod
    from ebvs_hybrid.errors import ModelError

    real_simulate = ebvs_hybrid.simulate
    import ebvs_hybrid.analysis.sweep_rows as rows_mod

    real_cached = rows_mod.cached_scenario
    real_sweep = sweep_mod.sweep

    def simulate(scenario, strategy=None, engine="continuous", q0=None, **kw):
        return real_simulate(_short(load_scenario(scenario)), strategy=strategy, engine=engine, q0=q0, **kw)

    def cached(key, expect=None):  # the shortened scenario: the fingerprint check is not what is fuzzed
        return _short(real_cached(key))

    def sweep(scenario, n, seed, strategies, out_path, executor=None, **kw):
        kw["progress"] = False
        return real_sweep(scenario, min(n, 2), seed, strategies, out_path, sweep_mod.LocalExecutor(1), **kw)

    class NoScheduler:
        def __init__(self, address, timeout=10.0):
            raise ModelError("scheduler", address, "a running dask scheduler (none in the fuzz test)")

    def stub(a):
        if getattr(a, "out", None) is not None:
            out_dir(a.out)
        return 0

    import ebvs_hybrid.engines.api as api_mod
    from ebvs_hybrid.cli import commands

    mp.setattr(ebvs_hybrid, "simulate", simulate)
    mp.setattr(api_mod, "simulate", simulate)
    mp.setattr(sweep_mod, "_cached_scenario", cached)
    mp.setattr(rows_mod, "cached_scenario", cached)
    mp.setattr(sweep_mod, "sweep", sweep)
    mp.setattr(sweep_mod, "DaskExecutor", NoScheduler)
    mp.setattr(commands, "cmd_demo", stub)
    mp.setattr(commands, "cmd_reproduce", stub)
    yield


def _run_cli(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = cli.main(argv)
    return rc, out.getvalue(), err.getvalue()


def _check_cli(argv, rc, err):
    assert rc in (0, 2), (argv, rc, err)
    if rc == 2:
        lines = err.splitlines()
        assert len(lines) == 1 and lines[0].startswith("ebvs: error: "), (argv, err)
        assert "Traceback" not in err


@CLI
@given(argvs())
def test_cli_returns_0_or_2_and_one_error_line(cli_files, argv):
    argv = _argv(argv, cli_files)
    with tempfile.TemporaryDirectory() as cwd, pytest.MonkeyPatch.context() as mp, _capped(mp):
        mp.chdir(cwd)
        rc, _, err = _run_cli(argv)
    event(f"{argv[0]} -> {rc}")
    _check_cli(argv, rc, err)


@CLI
@given(st.lists(st.text(max_size=10), max_size=6))
def test_cli_of_arbitrary_text(cli_files, argv):
    with tempfile.TemporaryDirectory() as cwd, pytest.MonkeyPatch.context() as mp, _capped(mp):
        mp.chdir(cwd)
        rc, _, err = _run_cli(argv)
    _check_cli(argv, rc, err)


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "paper-5.1", "unexpected\nsecond line"],
        ["frobnicate\u2028x"],
        ["simulate", "paper-5.1", "--strategy", "a\rb"],
        ["simulate", "\udcff.toml"],  # an argv byte that is not UTF-8 (surrogateescape)
        ["simulate", "paper-5.1", "--out", "/proc/version/x"],  # cannot be written
        ["sweep", "paper-5.1", "--n", "1", "--out", "a\x00b.csv"],  # a NUL (only possible in-process)
        ["simulate", "paper-5.1", "--out", ""],  # an empty directory name
        ["sweep", "paper-5.1", "--n", "1", "--out", "x.csv", "--workers", "100000"],
        ["--help"],
        ["simulate", "-h"],
    ],
)
def test_cli_odd_arguments(cli_files, argv):
    with tempfile.TemporaryDirectory() as cwd, pytest.MonkeyPatch.context() as mp, _capped(mp):
        mp.chdir(cwd)
        rc, _, err = _run_cli(argv)
    _check_cli(argv, rc, err)


def test_console_script_with_bytes_that_are_not_utf8(tmp_path):
    """The real process: argv bytes that do not decode, still one line and status 2."""
    import subprocess
    import sys

    p = subprocess.run(
        [sys.executable, "-m", "ebvs_hybrid.cli.main", "simulate", os.fsencode("bad\udcff\udcfe.toml")],
        capture_output=True,
        cwd=tmp_path,
    )
    assert p.returncode == 2
    lines = p.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(b"ebvs: error: ") and b"Traceback" not in p.stderr


# ------------------------------------------------------------------ the library's replace()
_SC = load_scenario("paper-5.1")
FIELDS = [f.name for f in __import__("dataclasses").fields(Scenario) if f.init]
replace_values = st.one_of(
    garbage,
    st.none(),
    st.sampled_from([(), (0.3, 0.1), (0.3, 0.1, 0.05), (0.1, 0.3, 0.05), ("a", "b", "c"), {"push_time_s": "x"}]),
    st.lists(st.floats(allow_nan=True), min_size=0, max_size=16).map(lambda v: __import__("numpy").array(v)),
)


@LOADER
@given(st.dictionaries(st.sampled_from(FIELDS), replace_values, min_size=1, max_size=3))
def test_replace_returns_a_scenario_or_raises_ebvs_error(changes):
    """``Scenario.replace`` validates again: any value in any field is a Scenario or an EbvsError."""
    _load_or_error(lambda: _SC.replace(**changes))


@LOADER
@given(
    st.dictionaries(
        st.sampled_from(
            [
                "pixel_noise_px",
                "noise_seed",
                "focal_error",
                "depth_error",
                "emc_translation_error_m",
                "emc_rpy_error_deg",
            ]
        ),
        replace_values,
        min_size=1,
        max_size=3,
    )
)
def test_uncertainty_returns_or_raises_ebvs_error(changes):
    from ebvs_hybrid.servo.uncertainty import Uncertainty

    _load_or_error(lambda: _SC.replace(uncertainty=Uncertainty(**changes)))


@pytest.mark.parametrize("q0", ["abc", [1, 2], [[0.0] * 7], [10**400] * 7, {"a": 1}])
def test_simulate_rejects_a_malformed_start(q0):
    with pytest.raises(EbvsError, match="^q0: "):
        ebvs_hybrid.simulate("paper-5.1", strategy="hold", engine="sampled", q0=q0)


def test_load_scenario_refuses_devices_and_pipes_without_blocking(tmp_path):
    """/dev/zero never ends and a FIFO blocks on open: both are refused before reading."""
    import threading

    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    results = {}

    def load(p):
        try:
            load_scenario(p)
        except EbvsError as exc:
            results[p] = str(exc)

    for p in ["/dev/zero", str(fifo), str(tmp_path)]:
        th = threading.Thread(target=load, args=(p,), daemon=True)
        th.start()
        th.join(timeout=10)
        assert not th.is_alive(), f"load_scenario({p!r}) blocked"
        assert "regular TOML file" in results[p]
