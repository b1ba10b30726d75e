"""Benchmarks of the engines, each figure also a ratio against the Machine Vision Toolbox's
IBVS step measured in the same process (``make bench``; ``--smoke`` for a tiny run). The
batch and continuous figures are also timed with the PA-10's speed limits off (``limits``:
the cost of the limits, limited over ideal, in the same run).

Timings on a shared machine are noisy: every figure is the best of a few repeats (three;
one in ``--smoke``), and the MVTB reference is measured before and after the rest (the
ratio uses their mean). Writes
JSON (``--out``, default ``benchmarks/results.json``) and prints a table.

    python benchmarks/run.py [--smoke] [--out FILE] [--n-batch 10000] [--n-sweep 10000]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

PAPER = ("paper-5.1", "paper-5.2")
STRATEGIES = ("ibvs", "hold", "predict")
TRIGGERS = ("periodic", "threshold", "self-triggered")


def best(fn, repeat):
    ts = []
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return min(ts), out


def best_pair(fa, fb, repeat):
    """``((t_a, out_a), (t_b, out_b))``: the fastest of ``repeat`` calls of each, the two
    alternating, so that a slow spell of the shared machine falls on both (a ratio of two
    figures timed minutes apart moved by tens of percent)."""
    ta, tb, oa, ob = [], [], None, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        oa = fa()
        t1 = time.perf_counter()
        ob = fb()
        ta.append(t1 - t0)
        tb.append(time.perf_counter() - t1)
    return (min(ta), oa), (min(tb), ob)


def mvtb_step(steps: int, repeat: int) -> float:
    """Seconds per ``IBVS.step`` of the MVTB (its documented four-point example, no graphics)."""
    from machinevisiontoolbox import IBVS, CentralCamera
    from machinevisiontoolbox.base import mkgrid
    from spatialmath import SE3

    def once():
        cam = CentralCamera.Default(name="")
        P = mkgrid(2, side=0.5, pose=SE3.Tz(3))
        pd = 200 * np.array([[-1, -1, 1, 1], [-1, 1, 1, -1]]) + np.c_[cam.pp]
        ib = IBVS(cam, P=P, p_d=pd, pose_0=SE3.Trans(1, 1, -3) * SE3.Rz(0.6), graphics=False)
        ib.init()
        ib.step(0)
        t0 = time.perf_counter()
        for k in range(steps):
            ib.step(k)
        return (time.perf_counter() - t0) / steps

    return min(once() for _ in range(repeat))


def single_runs(repeat: int) -> dict:
    """Per frame of the sampled engine: the whole run (set-up included) over its frames, and
    the steady loop (a run held to 300+ frames by a tiny tolerance)."""
    import ebvs_hybrid
    from ebvs_hybrid.engines.sampled.driver import run_sampled, run_sampled_reference

    out = {}
    for name in PAPER:
        sc = ebvs_hybrid.load_scenario(name)
        for st in STRATEGIES:
            run_sampled(sc, st)  # compile / warm the kernel cache
            t, r = best(lambda: run_sampled(sc, st), repeat)
            t_ref, _ = best(lambda: run_sampled_reference(sc, st), max(1, repeat // 2))
            out[f"{name}/{st}"] = {
                "frames": int(r.frames),
                "s_per_frame": t / r.frames,
                "reference_s_per_frame": t_ref / r.frames,
            }
    sc = ebvs_hybrid.load_scenario("paper-5.1").replace(tolerance_px=1e-12)
    for st in STRATEGIES:
        t, r = best(lambda: run_sampled(sc, st), repeat)
        out[f"steady/{st}"] = {"frames": int(r.frames), "s_per_frame": t / r.frames}
    return out


def batch_runs(n: int, repeat: int) -> dict:
    import ebvs_hybrid
    from ebvs_hybrid.scenario.perturbation import draw_valid_perturbations

    out = {}
    for name in PAPER:
        sc = ebvs_hybrid.load_scenario(name)
        # The starts are drawn (and the rejected ones redrawn) once, outside the engine's timing.
        t_draw, draws = best(lambda: draw_valid_perturbations(sc, n, 0, 1.0), 1)
        q0s = sc.q0[None, :] + np.radians(draws.dq)
        ideal = sc.replace(limits=False)  # the PA-10's speed limits off: what they cost
        for st in STRATEGIES:
            (t, b), (t_i, b_i) = best_pair(
                lambda: ebvs_hybrid.simulate_batch(sc, q0=q0s, strategy=st),
                lambda: ebvs_hybrid.simulate_batch(ideal, q0=q0s, strategy=st),
                repeat,
            )
            frames = int(b.metrics["frames"][b.valid].sum())
            frames_i = int(b_i.metrics["frames"][b_i.valid].sum())
            out[f"{name}/{st}"] = {
                "n": n,
                "valid": int(b.valid.sum()),
                "run_frames": frames,
                "s": t,
                "s_per_run_frame": t / max(frames, 1),
                "draw_s": t_draw,
                "ideal_s_per_run_frame": t_i / max(frames_i, 1),
                "limits_cost": (t / max(frames, 1)) / (t_i / max(frames_i, 1)),
            }
        # The scenario's own batch with its starts drawn inside (simulate_batch(n=...)) against
        # q0=the same starts: what drawing the valid starts adds, as a ratio of the two.
        st = getattr(sc.strategy, "value", sc.strategy)
        t_n, b_n = best(lambda: ebvs_hybrid.simulate_batch(sc, n=n, seed=0, strategy=st), repeat)
        t_q, _ = best(lambda: ebvs_hybrid.simulate_batch(sc, q0=b_n.q0, strategy=st), repeat)
        out[f"{name}/{st}"].update(drawn_s=t_n, drawn_over_given=t_n / t_q)
    return out


def vvs_calls(repeat: int) -> dict:
    """Seconds per VVS of an OFF_PREDICT entry (``estimate_pose`` from the goal pose on a
    paper run's last image before its first switch), the compiled step against the numpy
    loop with ``np.linalg.pinv`` every iteration (the reference)."""
    import ebvs_hybrid
    from ebvs_hybrid.hybrid.automaton import Automaton
    from ebvs_hybrid.servo import vvs

    out = {}
    for name in PAPER:
        sc = ebvs_hybrid.load_scenario(name)
        aut = Automaton(sc, "predict")
        r = ebvs_hybrid.simulate(sc, strategy="hold", engine="sampled")
        k = int(np.flatnonzero(r.mode != "ON")[0]) - 1  # the last image before the first OFF frame
        uv, cam, cMo0 = r.features[k], aut.camera_model, aut.cMo_end()
        n = 200

        def fast():
            for _ in range(n):
                est = vvs.estimate_pose(cam, sc.P_o, uv, cMo0=cMo0)
            return est

        def ref():
            for _ in range(n // 10):
                est = vvs._vvs(cam, sc.P_o, uv, np.array(cMo0), 1.0, 200, 1e-10, 5.0)
            return est

        t, est = best(fast, repeat)
        t_ref, est_ref = best(ref, max(1, repeat // 2))
        out[name] = {
            "iterations": int(est.iterations),
            "s_per_call": t / n,
            "reference_s_per_call": t_ref / (n // 10),
            "max_pose_difference": float(np.abs(est.cMo - est_ref.cMo).max()),
        }
    return out


def continuous_runs(repeat: int) -> dict:
    """One whole paper run of the continuous engine (certified scan on), set-up included:
    after (``backend="auto"``: the compiled model and the engine's own RK45 loop), before
    (``backend="reference"``: numpy and solve_ivp, the arc of record), and the compiled
    model under solve_ivp."""
    import ebvs_hybrid
    from ebvs_hybrid.engines.continuous.driver import run_continuous

    out = {}
    for name in PAPER:
        sc = ebvs_hybrid.load_scenario(name)
        for st in STRATEGIES:
            ideal = sc.replace(limits=False)
            run_continuous(sc, st)  # load / build the kernels
            run_continuous(ideal, st)
            # Runs of milliseconds: five times the repeats (a second in all), limited and ideal alternating.
            (t, r), (t_i, _) = best_pair(lambda: run_continuous(sc, st), lambda: run_continuous(ideal, st), 5 * repeat)
            t_ref, ref = best(lambda: run_continuous(sc, st, backend="reference"), max(1, repeat // 2))
            t_ivp, _ = best(
                lambda: run_continuous(sc, st, backend="compiled", integrator="solve_ivp"), max(1, repeat // 2)
            )
            out[f"{name}/{st}"] = {
                "s": t,
                "ideal_s": t_i,
                "limits_cost": t / t_i,
                "reference_s": t_ref,
                "compiled_solve_ivp_s": t_ivp,
                "outcome": r.outcome,
                "same_outcome": r.outcome == ref.outcome,
                "samples": int(len(r.t)),
            }
    return out


def trigger_runs(repeat: int) -> dict:
    """One whole run of each trigger rule on both engines, and of a 40 ms command delay on the
    sampled engine: ``backend="compiled"`` (the default) against ``"reference"``, warm."""
    import ebvs_hybrid
    from ebvs_hybrid.engines.continuous.driver import run_continuous
    from ebvs_hybrid.engines.sampled.driver import run_sampled

    cases = [(n, st, e, {}) for n in PAPER for st in TRIGGERS for e in ("sampled", "continuous")]
    cases += [("paper-5.2", st, "sampled", {"delay_s": 0.04}) for st in ("hold", "predict", "periodic")]
    out = {}
    for name, st, engine, change in cases:
        sc = ebvs_hybrid.load_scenario(name).replace(**change)
        run = run_sampled if engine == "sampled" else run_continuous
        run(sc, st, backend="compiled")  # load / build the kernel
        t, r = best(lambda: run(sc, st, backend="compiled"), repeat)
        t_ref, ref = best(lambda: run(sc, st, backend="reference"), max(1, repeat // 2))
        key = f"{name}/{st}/{engine}" + ("/delay-40ms" if change else "")
        out[key] = {"s": t, "reference_s": t_ref, "speedup": t_ref / t, "images": int(r.images_processed)}
        out[key]["same_outcome_and_images"] = (r.outcome, r.images_processed) == (ref.outcome, ref.images_processed)
    return out


def event_camera_runs(repeat: int) -> dict:
    """One whole sampled run with the emulated event camera (issue 21): paper-5.2 with ibvs and
    predict, moving-target with predict (woken by the events), against the same run with the
    frame camera; the events, the encoded bytes (AEDAT4, LZ4) and their time."""
    import ebvs_hybrid
    from ebvs_hybrid.analysis.event_load import with_event_camera
    from ebvs_hybrid.analysis.event_stream import event_camera_metrics

    out = {}
    for name, st in (("paper-5.2", "ibvs"), ("paper-5.2", "predict"), ("moving-target", "predict")):
        sc, ev = ebvs_hybrid.load_scenario(name), with_event_camera(name)
        ebvs_hybrid.simulate(sc, strategy=st, engine="sampled")  # load the kernel
        t_frame, _ = best(lambda: ebvs_hybrid.simulate(sc, strategy=st, engine="sampled"), repeat)
        t, r = best(lambda: ebvs_hybrid.simulate(ev, strategy=st, engine="sampled"), repeat)
        t_enc, m = best(lambda: event_camera_metrics(r), repeat)
        out[f"{name}/{st}"] = {
            "s": t,
            "frame_camera_s": t_frame,
            "encode_s": t_enc,
            "frames": int(r.frames),
            "events": m["event_camera_events"],
            "bytes": m["event_camera_bytes"],
            "outcome": r.outcome,
        }
    return out


def sweep_run(n: int, engine: str = "sampled", backend: str = "auto", seed: int = 0) -> dict:
    """``ebvs sweep paper-5.1`` of n runs x 3 strategies (default workers) in a subprocess:
    wall time and the peak RSS of the sweep's processes."""
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "sweep.csv")
        cmd = [
            sys.executable,
            "-m",
            "ebvs_hybrid.cli.main",
            "sweep",
            "paper-5.1",
            "--n",
            str(n),
            "--seed",
            str(seed),
            "--strategies",
            ",".join(STRATEGIES),
            "--engine",
            engine,
            "--backend",
            backend,
            "--out",
            out,
        ]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        tree_peak = _poll_tree_rss(proc)
        err = proc.stderr.read()
        proc.wait()
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if proc.returncode != 0:
            lines = [x for x in err.splitlines() if "Warning" not in x and "warnings.warn" not in x]
            raise RuntimeError(f"sweep failed ({proc.returncode}): " + "\n".join(lines)[-1500:])
        with open(out) as fh:
            rows = sum(1 for _ in fh) - 1
    # ru_maxrss (KiB on Linux): the largest single process (the CLI or one of its workers);
    # the tree figure sums the RSS of the CLI and its workers, sampled every 50 ms.
    return {
        "n": n,
        "seed": seed,
        "engine": engine,
        "backend": backend,
        "strategies": len(STRATEGIES),
        "rows": rows,
        "s": wall,
        "peak_rss_largest_process_mib": after.ru_maxrss / 1024,
        "peak_rss_tree_mib": tree_peak,
        "cpu_s": (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime),
    }


def continuous_sweeps(n: int, n_before: int) -> dict:
    """The continuous engine's sweep (the target's command: paper-5.1, seed 1, three
    strategies) after, and before (the reference backend) on ``n_before`` runs, projected to
    ``n`` by its time per row (a 1000-run reference sweep takes minutes)."""
    after = sweep_run(n, "continuous", "auto", seed=1)
    before = sweep_run(n_before, "continuous", "reference", seed=1)
    before["projected_s_for_n"] = before["s"] * n / max(n_before, 1)
    return {"after": after, "before": before}


def _poll_tree_rss(proc) -> float | None:
    """Peak of the summed RSS (MiB) of ``proc`` and its descendants, or None without psutil."""
    try:
        import psutil
    except ImportError:
        return None
    peak = 0
    try:
        root = psutil.Process(proc.pid)
    except psutil.Error:
        return None
    while proc.poll() is None:
        total = 0
        try:
            for p in [root, *root.children(recursive=True)]:
                with contextlib.suppress(psutil.Error):  # a worker that just ended
                    total += p.memory_info().rss
        except psutil.Error:
            pass
        peak = max(peak, total)
        time.sleep(0.05)
    return peak / 2**20


def _report_rows(n_rows: int, n_strategies: int, seed: int = 0) -> list[dict]:
    """``n_rows`` sweep rows over ``n_strategies`` toy strategies (registered here, each a plain
    hold), the metrics drawn at random: the report only reads them."""
    from ebvs_hybrid.analysis.sweep import COLUMNS, DQ_COLUMNS
    from ebvs_hybrid.hybrid.modes import Mode
    from ebvs_hybrid.hybrid.strategies import REGISTRY, StrategyPlugin, register

    names = [f"toy{i}" for i in range(n_strategies)]
    for i, name in enumerate(names):
        if name not in REGISTRY:
            register(StrategyPlugin(name, Mode.OFF_HOLD, f"toy {i}", f"C{i % 10}"))
    rng = np.random.default_rng(seed)
    rows = []
    for run in range(max(1, n_rows // n_strategies)):
        dq = rng.normal(0.0, 5.0, len(DQ_COLUMNS))
        for name in names:
            ok = bool(rng.random() < 0.7)
            row = {c: float(rng.normal(1.0, 2.0)) for c in COLUMNS if c.startswith("robustness_")}
            row.update(zip(DQ_COLUMNS, map(float, dq)))
            row.update(
                run=run,
                strategy=name,
                converged=ok,
                outcome="converged" if ok else "feature_left_image",
                n_events=int(rng.integers(0, 6)),
                off_intervals=int(rng.integers(0, 3)),
                images_processed=int(rng.integers(50, 300)),
                t_converge=float(rng.uniform(1, 5)) if ok else float("nan"),
                final_error_px=float(rng.uniform(0, 2)),
                min_border_margin_px=float(rng.normal(20, 30)),
                min_inter_event_time=float(rng.uniform(0.01, 1)),
                dq_norm_deg=float(np.linalg.norm(dq)),
                invalid_reason="",
            )
            rows.append(row)
    return rows


def report_scaling(n_rows: int, n_strategies: int, repeat: int) -> dict:
    """``ebvs report``'s ``build_report`` on a sweep file (written with ``write_results``, read
    back) of R rows and S toy strategies, at (R, S), (4R, S) and (R, 4S): the seconds and the
    ratios to (R, S) (a linear report gives about 4, a quadratic one 16)."""
    from ebvs_hybrid.analysis.sweep import read_results, write_results
    from ebvs_hybrid.report.study import build_report

    out = {}
    with tempfile.TemporaryDirectory() as d:
        warm = os.path.join(d, "warm.csv")
        write_results(_report_rows(40, 2), warm)
        build_report(read_results(warm))  # imports, fonts, caches
        for key, (r, s) in {
            "R,S": (n_rows, n_strategies),
            "4R,S": (4 * n_rows, n_strategies),
            "R,4S": (n_rows, 4 * n_strategies),
        }.items():
            path = os.path.join(d, f"{r}-{s}.csv")
            write_results(_report_rows(r, s), path)
            rows = read_results(path)
            t, _ = best(lambda: build_report(rows), repeat)
            out[key] = {"rows": len(rows), "strategies": s, "s": t}
    for v in out.values():
        v["ratio"] = v["s"] / out["R,S"]["s"]
    return out


def print_report_scaling(rs: dict) -> None:
    print(f"\n{'report (build_report)':28s} {'rows':>6s} {'strats':>6s} {'s':>7s} {'ratio':>6s}")
    for k, v in rs.items():
        print(f"{k:28s} {v['rows']:6d} {v['strategies']:6d} {v['s']:7.2f} {v['ratio']:6.2f}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--smoke", action="store_true", help="tiny sizes (CI): the script works, the figures mean nothing")
    p.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "results.json"))
    p.add_argument("--n-batch", type=int, default=10_000)
    p.add_argument("--n-sweep", type=int, default=10_000)
    p.add_argument("--n-continuous-sweep", type=int, default=1000)
    p.add_argument("--n-continuous-sweep-before", type=int, default=40)
    p.add_argument("--report-rows", type=int, default=400)
    p.add_argument("--report-strategies", type=int, default=10)
    p.add_argument("--only-report", action="store_true", help="only the report's scaling (seconds)")
    a = p.parse_args(argv)
    if a.smoke:
        a.n_batch, a.n_sweep, a.n_continuous_sweep, a.n_continuous_sweep_before = 20, 8, 8, 2
    rep = 1 if a.smoke else 3
    steps = 30 if a.smoke else 400
    if a.smoke:
        a.report_rows, a.report_strategies = 40, 2
    rs = report_scaling(a.report_rows, a.report_strategies, 1 if a.smoke else 2)
    if a.only_report:
        print_report_scaling(rs)
        return 0

    mv0 = mvtb_step(steps, rep)
    single = single_runs(rep)
    vv = vvs_calls(rep)
    batch = batch_runs(a.n_batch, rep)
    cont = continuous_runs(1 if a.smoke else 3)
    trig = trigger_runs(1 if a.smoke else 3)
    evc = event_camera_runs(1 if a.smoke else 3)
    sw = sweep_run(a.n_sweep)
    csw = continuous_sweeps(a.n_continuous_sweep, a.n_continuous_sweep_before)
    mv1 = mvtb_step(steps, rep)
    mv = 0.5 * (mv0 + mv1)

    for v in single.values():
        v["speedup_vs_mvtb_step"] = mv / v["s_per_frame"]
    for v in vv.values():
        v["in_mvtb_steps"] = v["s_per_call"] / mv
        v["reference_in_mvtb_steps"] = v["reference_s_per_call"] / mv
    for v in batch.values():
        v["speedup_vs_mvtb_step"] = mv / v["s_per_run_frame"]
    for v in cont.values():
        v["in_mvtb_steps"] = v["s"] / mv
        v["reference_in_mvtb_steps"] = v["reference_s"] / mv
        v["compiled_solve_ivp_in_mvtb_steps"] = v["compiled_solve_ivp_s"] / mv
    sw["in_mvtb_steps"] = sw["s"] / mv
    for v in csw.values():
        v["in_mvtb_steps"] = v["s"] / mv
    res = {
        "smoke": a.smoke,
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(), "platform": platform.platform()},
        "mvtb_ibvs_step_s": {"before": mv0, "after": mv1, "mean": mv},
        "single_run_per_frame": single,
        "vvs_per_call": vv,
        "batch_per_run_frame": batch,
        "continuous_wall": cont,
        "trigger_runs": trig,
        "event_camera_runs": evc,
        "sweep": sw,
        "continuous_sweep": csw,
        "report_scaling": rs,
    }
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with open(a.out, "w") as fh:
        json.dump(res, fh, indent=2)

    us = 1e6
    print(f"MVTB IBVS.step: {mv * us:.1f} us (before {mv0 * us:.1f}, after {mv1 * us:.1f})")
    print(f"\n{'single run (sampled)':28s} {'frames':>6s} {'us/frame':>9s} {'x MVTB':>7s} {'ref us/frame':>12s}")
    for k, v in single.items():
        ref = f"{v['reference_s_per_frame'] * us:12.1f}" if "reference_s_per_frame" in v else ""
        print(f"{k:28s} {v['frames']:6d} {v['s_per_frame'] * us:9.2f} {v['speedup_vs_mvtb_step']:7.1f} {ref}")
    print(f"\n{'VVS at an OFF_PREDICT entry':28s} {'iter':>6s} {'us/call':>9s} {'ref us/call':>12s} {'pose diff':>10s}")
    for k, v in vv.items():
        print(
            f"{k:28s} {v['iterations']:6d} {v['s_per_call'] * us:9.1f} {v['reference_s_per_call'] * us:12.1f} {v['max_pose_difference']:10.1e}"
        )
    print(
        f"\n{f'batch (N={a.n_batch})':28s} {'run-frames':>10s} {'s':>7s} {'us/run-frame':>12s} {'x MVTB':>7s} "
        f"{'n= / q0=':>8s} {'limits':>6s}"
    )
    for k, v in batch.items():
        drawn = f"{v['drawn_over_given']:8.2f}" if "drawn_over_given" in v else ""
        print(
            f"{k:28s} {v['run_frames']:10d} {v['s']:7.2f} {v['s_per_run_frame'] * us:12.3f} {v['speedup_vs_mvtb_step']:7.1f} {drawn:>8s} {v['limits_cost']:6.2f}"
        )
    print(
        f"\n{'continuous engine, one run':28s} {'ms':>7s} {'MVTB steps':>10s} {'ref ms':>8s} {'ref steps':>9s} {'ivp ms':>7s} {'limits':>6s}"
    )
    for k, v in cont.items():
        print(
            f"{k:28s} {v['s'] * 1e3:7.1f} {v['in_mvtb_steps']:10.0f} {v['reference_s'] * 1e3:8.0f} "
            f"{v['reference_in_mvtb_steps']:9.0f} {v['compiled_solve_ivp_s'] * 1e3:7.1f} {v['limits_cost']:6.2f}"
        )
    print(f"\n{'trigger rules and delay, one run':44s} {'ms':>7s} {'ref ms':>8s} {'x ref':>6s} {'images':>6s}")
    for k, v in trig.items():
        print(f"{k:44s} {v['s'] * 1e3:7.1f} {v['reference_s'] * 1e3:8.1f} {v['speedup']:6.1f} {v['images']:6d}")
    print(
        f"\n{'event camera, one sampled run':28s} {'s':>6s} {'frame s':>8s} {'encode s':>9s} {'events':>8s} {'bytes':>9s}"
    )
    for k, v in evc.items():
        print(
            f"{k:28s} {v['s']:6.2f} {v['frame_camera_s']:8.3f} {v['encode_s']:9.3f} {v['events']:8d} {v['bytes']:9d} {v['outcome']}"
        )
    tree = "n/a" if sw["peak_rss_tree_mib"] is None else f"{sw['peak_rss_tree_mib']:.0f} MiB"
    print(
        f"\nsweep paper-5.1 {sw['n']} runs x {sw['strategies']} strategies (sampled, {sw['rows']} rows): "
        f"{sw['s']:.1f} s wall, {sw['cpu_s']:.1f} s CPU; peak RSS: all processes {tree}, "
        f"largest process {sw['peak_rss_largest_process_mib']:.0f} MiB"
    )
    ca, cb = csw["after"], csw["before"]
    print(
        f"sweep paper-5.1 --seed 1 {ca['n']} runs x 3 strategies (continuous, {ca['rows']} rows): {ca['s']:.1f} s wall, "
        f"{ca['cpu_s']:.1f} s CPU; reference backend: {cb['s']:.1f} s for {cb['n']} runs, {cb['projected_s_for_n']:.0f} s "
        f"projected to {ca['n']}"
    )
    print_report_scaling(rs)
    print(f"\nwritten {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
