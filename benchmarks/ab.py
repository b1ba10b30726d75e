"""Before and after, timed alternating: two installs of ebvs-hybrid on the same starts.

A figure of ``make bench`` against one from another hour cannot show a 5 % change on a
shared machine (its ratios moved by up to two times within a day, docs/results.md,
*Performance*). This runs the same probe in two interpreters (each its own install, e.g. a
worktree of an old commit with its own ``.venv``), alternating, each probe a fresh process,
and prints the fastest of the rounds side by side:

- the batch, per run-frame, on the same 10⁴ starts of each paper scenario (drawn once by the
  *after* install and saved, so both run the same starts);
- the six continuous paper runs, CPU time, 8 rounds of the six in a build, 5 builds a probe.

``--after-limits off`` runs the after install with ``limits = false`` (the model of an
install from before the speed limits); ``both`` runs it twice, off and on.

``--count`` counts instructions instead of timing (valgrind's callgrind, needs ``valgrind``
and ``callgrind_control`` on the path): each install once, the batch on the first
``--count-n`` (2000) of the saved starts and 20 of each continuous paper run, counted between
``callgrind_control -i on`` and ``-i off``. The count does not depend on what else the
machine runs (two runs of one install agree to < 0.1 %), so one round settles a few per cent
that timing here cannot; it is about 50 times slower than the code itself (~10 min).

Usage::

    python benchmarks/ab.py BEFORE_PYTHON AFTER_PYTHON [--rounds 5] [--after-limits both]

e.g. ``git worktree add --detach /tmp/old 59d5a18 && make -C /tmp/old .venv/.installed-test``,
then ``python benchmarks/ab.py /tmp/old/.venv/bin/python .venv/bin/python``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

PAPER = ("paper-5.1", "paper-5.2")
STRATEGIES = ("ibvs", "hold", "predict")


def probe(out_path: str, limits: str, starts_dir: str, builds: int = 5) -> None:
    """One probe in this interpreter: ``{figure: seconds}`` written to ``out_path``."""
    import numpy as np

    import ebvs_hybrid
    from ebvs_hybrid.engines.continuous.driver import run_continuous

    def scenario(name):
        sc = ebvs_hybrid.load_scenario(name)
        return sc.replace(limits=False) if limits == "off" else sc

    res: dict = {}
    runs = []
    for name in PAPER:
        sc = scenario(name)
        q0 = np.load(os.path.join(starts_dir, f"{name}.npy"))
        for st in STRATEGIES:
            ebvs_hybrid.simulate_batch(sc, q0=q0[:50], strategy=st)  # load the kernel
            ts = []
            for _ in range(2):
                t0 = time.perf_counter()
                b = ebvs_hybrid.simulate_batch(sc, q0=q0, strategy=st)
                ts.append(time.perf_counter() - t0)
            res[f"batch {name}/{st} (ns a run-frame)"] = min(ts) / int(b.metrics["frames"][b.valid].sum())
            run_continuous(sc, st)
            runs.append((sc, st))
    per_build = []
    for _ in range(builds):
        t0 = time.process_time()
        for _ in range(8):
            for sc, st in runs:
                run_continuous(sc, st)
        per_build.append((time.process_time() - t0) / (8 * len(runs)))
    res["continuous paper run, fastest build (ms)"] = min(per_build)
    res["continuous paper run, median build (ms)"] = sorted(per_build)[len(per_build) // 2]
    with open(out_path, "w") as fh:
        json.dump(res, fh)


def count_probe(out_path: str, limits: str, starts_dir: str, n: int, runs: int = 20) -> None:
    """:func:`probe`'s figures as instruction counts, in this interpreter running under
    callgrind with ``--instr-atstart=no``: ``{figure: instructions}`` a run-frame (batch) or a
    run (continuous), written to ``out_path``."""
    import numpy as np

    import ebvs_hybrid
    from ebvs_hybrid.engines.continuous.driver import run_continuous

    pid = str(os.getpid())

    def control(*args) -> str:
        return subprocess.run(["callgrind_control", *args, pid], check=True, capture_output=True, text=True).stdout

    def counted(work) -> float:
        control("-z")
        control("-i", "on")
        value = work()
        totals = control("-e")  # read while on (off, callgrind reports nothing)
        control("-i", "off")
        return int(totals.split()[-1].replace(",", "")), value

    empty, _ = counted(lambda: None)  # the on/off calls themselves
    res: dict = {}
    for name in PAPER:
        sc = ebvs_hybrid.load_scenario(name)
        sc = sc.replace(limits=False) if limits == "off" else sc
        q0 = np.load(os.path.join(starts_dir, f"{name}.npy"))[:n]
        for st in STRATEGIES:
            ebvs_hybrid.simulate_batch(sc, q0=q0[:50], strategy=st)  # load the kernel
            ir, b = counted(lambda: ebvs_hybrid.simulate_batch(sc, q0=q0, strategy=st))
            res[f"batch {name}/{st} (instructions a run-frame)"] = (ir - empty) / int(
                b.metrics["frames"][b.valid].sum()
            )
            run_continuous(sc, st)
            ir, _ = counted(lambda: [run_continuous(sc, st) for _ in range(runs)])
            res[f"continuous {name}/{st} (M instructions a run)"] = (ir - empty) / runs / 1e6
    with open(out_path, "w") as fh:
        json.dump(res, fh)


def draw_starts(python: str, starts_dir: str, n: int) -> None:
    code = (
        "import numpy as np, ebvs_hybrid\n"
        "from ebvs_hybrid.scenario.perturbation import draw_valid_perturbations\n"
        f"for name in {PAPER!r}:\n"
        "    sc = ebvs_hybrid.load_scenario(name)\n"
        f"    d = draw_valid_perturbations(sc, {n}, 0, 1.0)\n"
        f"    np.save({starts_dir!r} + '/' + name + '.npy', sc.q0[None, :] + np.radians(d.dq))\n"
    )
    subprocess.run([python, "-c", code], check=True)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("before", nargs="?", help="the interpreter of the install before")
    p.add_argument("after", nargs="?", help="the interpreter of the install after")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--n", type=int, default=10_000, help="batch starts per scenario")
    p.add_argument("--after-limits", choices=("on", "off", "both"), default="both")
    p.add_argument("--builds", type=int, default=5, help="builds of the continuous runs a probe")
    p.add_argument("--count", action="store_true", help="count instructions (callgrind) instead of timing")
    p.add_argument("--count-n", type=int, default=2000, help="batch starts per scenario when counting")
    p.add_argument("--count-runs", type=int, default=20, help="runs of each continuous figure when counting")
    p.add_argument("--probe", nargs=3, metavar=("OUT", "LIMITS", "STARTS"), help=argparse.SUPPRESS)
    p.add_argument("--count-probe", nargs=3, metavar=("OUT", "LIMITS", "STARTS"), help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.probe:
        probe(*a.probe, builds=a.builds)
        return 0
    if a.count_probe:
        count_probe(*a.count_probe, n=a.count_n, runs=a.count_runs)
        return 0
    if not (a.before and a.after):
        p.error("BEFORE_PYTHON and AFTER_PYTHON are required")
    a.before, a.after = os.path.abspath(a.before), os.path.abspath(a.after)  # the probes run elsewhere
    configs = [("before", a.before, "na")]
    configs += [
        (f"after, limits {lim}", a.after, lim)
        for lim in (("off", "on") if a.after_limits == "both" else (a.after_limits,))
    ]
    if a.count and not (shutil.which("valgrind") and shutil.which("callgrind_control")):
        print("ab.py: --count needs valgrind and callgrind_control on the path", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        draw_starts(a.after, tmp, a.n if not a.count else a.count_n)
        results: dict = {c[0]: [] for c in configs}
        for r in range(1 if a.count else a.rounds):
            for label, python, limits in configs:
                out = os.path.join(tmp, "probe.json")
                me = [python, os.path.abspath(__file__)]
                if a.count:
                    grind = ["valgrind", "--tool=callgrind", "--instr-atstart=no", "--callgrind-out-file=/dev/null"]
                    cmd = grind + me + ["--count-probe", out, limits, tmp]
                    cmd += ["--count-n", str(a.count_n), "--count-runs", str(a.count_runs)]
                else:
                    cmd = me + ["--probe", out, limits, tmp, "--builds", str(a.builds)]
                # cwd: the temporary folder, so that each install imports its own package
                subprocess.run(cmd, check=True, cwd=tmp, stderr=subprocess.DEVNULL if a.count else None)
                with open(out) as fh:
                    results[label].append(json.load(fh))
            print(f"round {r + 1} done", file=sys.stderr)
    keys = list(results["before"][0])
    labels = [c[0] for c in configs]
    print(f"{'figure':48s} " + " ".join(f"{lb:>18s}" for lb in labels) + "   after/before")
    for k in keys:
        scale = 1.0 if a.count else 1e9 if k.startswith("batch") else 1e3
        best = [min(r[k] for r in results[lb]) for lb in labels]
        ratios = " ".join(f"{b / best[0]:.3f}" for b in best[1:])
        print(f"{k:48s} " + " ".join(f"{b * scale:18.2f}" for b in best) + f"   {ratios}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
