"""ebvs_hybrid.engines.work: work bounded up front, and library misuse as EbvsError (issue 12).

Every case of the issue that ran for hours or asked for gigabytes is refused at once in one
line naming the fields and the bound; the sampled records no longer reserve every frame up
to t_max (a run that converges in a few frames holds a few frames)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from ebvs_hybrid.engines.api import simulate
from ebvs_hybrid.engines.sampled import records
from ebvs_hybrid.engines.sampled.batch import simulate_batch
from ebvs_hybrid.engines.sampled.records import GROW_FROM, RunRecord
from ebvs_hybrid.engines.work import MAX_FRAMES, MAX_STEPS, check_work, frames
from ebvs_hybrid.errors import EbvsError, ModelError
from ebvs_hybrid.hybrid.automaton import Automaton
from ebvs_hybrid.scenario.definition import load_scenario

SC = load_scenario("paper-5.1")


def refused_fast(fn, match):
    t0 = time.perf_counter()
    with pytest.raises(ModelError, match=match) as info:
        fn()
    assert time.perf_counter() - t0 < 5  # refused up front, not after the work
    assert "\n" not in str(info.value)
    return str(info.value)


def test_a_frame_period_of_1e5_s_for_an_hour_is_refused_on_both_engines():
    sc = SC.replace(t_max=3600.0).with_frame_period(1e-5)
    assert frames(sc) == 360_000_001 > MAX_FRAMES
    for engine in ("sampled", "continuous"):
        msg = refused_fast(lambda e=engine: simulate(sc, "hold", engine=e), "frame_period_s")
        assert "360000001 frames" in msg and f"at most {MAX_FRAMES}" in msg
    refused_fast(lambda: simulate_batch(sc, n=2), "frames")


def test_the_smallest_step_bound_is_refused_where_it_would_not_finish():
    sc = SC.replace(max_step=1e-6)  # the field's own minimum: ~80 min for paper-5.1
    msg = refused_fast(lambda: simulate(sc, "hold", engine="continuous"), "hybrid.max_step_s")
    assert f"t_max / {MAX_STEPS}" in msg
    check_work(sc, "sampled")  # the sampled engine takes no solver steps
    check_work(SC.replace(max_step=SC.t_max / MAX_STEPS), "continuous")  # the bound itself is allowed


def test_zeno_jumps_has_a_bound_that_finishes():
    with pytest.raises(ModelError, match=r"hybrid.zeno_jumps.*\[2, 1000\]"):
        SC.replace(zeno_jumps=100_000)


def test_a_batch_that_cannot_fit_is_one_line_not_a_memory_error():
    refused_fast(lambda: simulate_batch(SC, n=10**9), "runs at once")


def test_the_sampled_records_grow_with_the_frames(monkeypatch):
    sc = SC.replace(t_max=3000.0)
    rec = RunRecord(Automaton(sc, "hold"), frames(sc))
    assert len(rec.J) == GROW_FROM < frames(sc)  # nothing reserved up to t_max
    fine = SC.with_frame_period(0.004)  # more frames than GROW_FROM: the buffers grow, nothing lost
    r = simulate(fine, "hold", engine="sampled", backend="reference")
    assert r.metrics["frames"] > 2 * GROW_FROM and r.q.shape[0] == r.metrics["frames"]
    monkeypatch.setattr(records, "GROW_FROM", 10**6)  # the old way: every frame reserved at the start
    whole = simulate(fine, "hold", engine="sampled", backend="reference")
    for name in ("q", "twist", "features", "j", "mode"):
        np.testing.assert_array_equal(getattr(r, name), getattr(whole, name))


@pytest.mark.parametrize(
    "call, field",
    [
        (lambda: simulate_batch(SC, q0=SC.q0[None], strategy="x"), "strategy"),
        (lambda: SC.replace(foo=1), "foo"),
        (lambda: SC.replace(wMo=np.eye(4)), "wMo"),
        (lambda: SC.with_frame_period("a"), "frame_period"),
        (lambda: simulate(SC, q0=SC.q0 + 1j), "q0"),
        (lambda: simulate_batch(SC, q0=SC.q0[None] + 0.5j), "q0"),
        (lambda: SC.replace(q0=SC.q0.astype(complex)), "initial.q_deg"),
        (lambda: simulate(SC, strategy="nope"), "strategy"),
    ],
)
def test_library_misuse_is_an_ebvs_error(call, field):
    with pytest.raises(EbvsError, match=field):
        call()


def test_a_start_past_a_joint_limit_names_the_joint_its_value_and_limits():
    q = SC.q0.copy()
    q[3] = SC.robot.qlim[1, 3] + 1e-9  # just past: a rounded message would show the limit itself
    with pytest.raises(ModelError) as info:
        SC.replace(q0=q)
    msg = str(info.value)
    deg = float(np.degrees(q[3]))
    lo, hi = np.degrees(SC.robot.qlim[:, 3])
    assert msg.startswith("initial.q_deg[3]: got ") and repr(deg) in msg and "joint 4" in msg
    assert repr(float(lo)) in msg and repr(float(hi)) in msg and float(repr(deg)) > hi


def test_an_event_camera_is_refused_by_a_sampled_batch_only():
    from ebvs_hybrid.model.sensor import SensorModel

    ev = load_scenario("paper-5.2").replace(sensor=SensorModel(kind="event-camera"))
    check_work(ev, "sampled")  # the emulation, on a single run
    check_work(ev, "continuous")  # the wake guard
    check_work(ev, "continuous", batch=True)  # a continuous sweep's rows are single runs
    with pytest.raises(ModelError, match="sensor.kind"):
        check_work(ev, "sampled", batch=True)


def test_a_continuous_sweep_with_the_event_camera(tmp_path):
    from ebvs_hybrid.analysis import sweep as sweep_mod
    from ebvs_hybrid.model.sensor import SensorModel
    from ebvs_hybrid.scenario.definition import scenario_to_toml

    sc = load_scenario("moving-target").replace(sensor=SensorModel(kind="event-camera"))
    path = tmp_path / "moving-target-ev.toml"
    path.write_text(scenario_to_toml(sc))
    rows = sweep_mod.sweep(
        str(path),
        2,
        0,
        "predict",
        tmp_path / "out.csv",
        sweep_mod.LocalExecutor(1),
        progress=False,
        engine="continuous",
    )
    assert [r["outcome"] for r in rows] == ["converged", "converged"]  # woken by the push
    blind = sweep_mod.sweep(
        "moving-target",
        2,
        0,
        "predict",
        tmp_path / "frame.csv",
        sweep_mod.LocalExecutor(1),
        progress=False,
        engine="continuous",
    )
    assert [r["outcome"] for r in blind] == ["local_minimum", "local_minimum"]  # the same starts, a frame camera
