"""ebvs compare (ebvs_hybrid.analysis.compare): the rows against the runs they summarise, the
periodic ladder's bracket, the verdicts on hand-made rows, the CSV and the command line."""

import csv
import math

import numpy as np
import pytest

import ebvs_hybrid
from ebvs_hybrid.analysis.compare import COLUMNS, Config, compare, csv_text, verdicts
from ebvs_hybrid.analysis.intervals import wilson_interval
from ebvs_hybrid.cli.main import main


@pytest.fixture(scope="module")
def rows():
    return compare("paper-5.1", n=3, seed=2, sigmas=(0.5,), self_sigmas=(0.9,), paper=("hold",), delays=(0.0, 0.3))


def test_a_row_is_the_mean_of_its_runs(rows):
    from ebvs_hybrid.scenario.definition import load_scenario
    from ebvs_hybrid.scenario.perturbation import draw_perturbations

    sc = load_scenario("paper-5.1")
    q0s = sc.q0[None, :] + np.radians(draw_perturbations(sc, 3, 2))
    row = next(r for r in rows if r["label"] == "threshold σ=0.5")
    runs = []
    for q in q0s:
        try:
            runs.append(ebvs_hybrid.simulate(sc.replace(q0=q, sigma=0.5), "threshold", engine="sampled"))
        except ebvs_hybrid.ModelError:
            continue
    assert row["runs"] == len(runs) > 0
    assert row["images_processed"] == pytest.approx(np.mean([r.images_processed for r in runs]))
    conv = [r.t_final for r in runs if r.outcome == "converged"]
    assert row["success_rate"] == len(conv) / len(runs)
    assert row["t_converge_s"] == pytest.approx(np.mean(conv))
    # self-triggered and periodic need only the processed frames, threshold reads every frame
    assert row["frame_camera_mb"] == pytest.approx(np.mean([r.frames for r in runs]) * 640 * 480 / 1e6)


@pytest.mark.parametrize("label", ["hold", "threshold σ=0.5", "self-triggered σ=0.9", "ibvs", "periodic m=2"])
def test_the_frame_camera_load_is_dataloads(rows, label):
    """compare's frame_camera_mb is the mean of analysis.dataload's frame_camera_bytes of the
    runs it summarises (one byte count of the frame camera, for every kind of strategy)."""
    from ebvs_hybrid.analysis.compare import starts
    from ebvs_hybrid.analysis.dataload import data_load
    from ebvs_hybrid.scenario.definition import load_scenario

    row = next(r for r in rows if r["label"] == label)
    cfg = Config(row["strategy"], row["image_every"] or None, row["sigma"] or None)
    sc = cfg.scenario(load_scenario("paper-5.1"))
    loads = []
    for q in starts(sc, 3, 2):
        try:
            s = sc.replace(q0=q)
        except ebvs_hybrid.ModelError:
            continue
        loads.append(data_load(ebvs_hybrid.simulate(s, cfg.strategy, engine="sampled"), s)["frame_camera_bytes"])
    assert row["runs"] == len(loads) > 0
    assert row["frame_camera_mb"] == pytest.approx(np.mean(loads) / 1e6, rel=1e-12)


def test_the_delay_column_is_the_largest_delay_at_which_95_percent_of_the_starts_converge(rows):
    from ebvs_hybrid.analysis.compare import starts
    from ebvs_hybrid.scenario.definition import load_scenario

    sc = load_scenario("paper-5.1").replace(image_every=4)
    for label, strategy in (("periodic m=4", "periodic"), ("hold", "hold")):
        row = next(r for r in rows if r["label"] == label)
        ok = {}
        for d in (0.0, 0.3):  # every valid start, run alone with the delay
            runs = []
            for q in starts(sc, 3, 2):
                try:
                    runs.append(ebvs_hybrid.simulate(sc.replace(q0=q, delay_s=d), strategy, engine="sampled").converged)
                except ebvs_hybrid.ModelError:
                    continue
            ok[d] = sum(runs) >= 0.95 * len(runs)
        expected = 0.3 if ok[0.0] and ok[0.3] else 0.0 if ok[0.0] else math.nan
        assert row["max_delay_s"] == expected or (math.isnan(expected) and math.isnan(row["max_delay_s"]))


def test_the_periodic_ladder_brackets_every_event_based_strategy(rows):
    events = [r["images_processed"] for r in rows if r["family"] != "periodic"]
    ladder = [r for r in rows if r["family"] == "periodic"]
    assert ladder[0]["label"] == "ibvs" and [r["image_every"] for r in ladder[1:]][:2] == [2, 3]
    counts = [r["images_processed"] for r in ladder]
    assert max(counts) >= max(events) and min(counts) <= min(events)
    assert all(a >= b for a, b in zip(counts, counts[1:]))  # fewer images as m grows


def _row(label, family, images, success, t):
    return dict(label=label, family=family, images_processed=images, success_rate=success, t_converge_s=t)


def test_verdicts_take_the_periodic_row_at_or_under_the_budget():
    rows = [
        _row("a", "paper", 20.0, 1.0, 2.0),  # vs p10 (the most images not above 20): better on both
        _row("b", "paper", 12.0, 0.5, 1.0),  # vs p10: less success, faster: mixed
        _row("c", "paper", 5.0, 1.0, 1.0),  # nothing at or under 5
        _row("d", "paper", 30.0, 1.0, 3.5),  # vs p30: equal on both
        _row("e", "paper", 30.0, 0.0, math.nan),  # never converges: loses
        _row("p30", "periodic", 30.0, 1.0, 3.5),
        _row("p10", "periodic", 10.0, 0.9, 3.0),
    ]
    got = {v["label"]: (v["periodic"], v["verdict"]) for v in verdicts(rows)}
    assert got == {
        "a": ("p10", "beats"),
        "b": ("p10", "mixed"),
        "c": (None, "unbracketed"),
        "d": ("p30", "ties"),
        "e": ("p30", "loses"),
    }


def test_wilson_is_the_textbook_interval():
    lo, hi = wilson_interval(8, 10)  # Wilson (1927): centre (p + z²/2n)/(1 + z²/n), z = 1.96
    z = 1.959963984540054
    c, h = (0.8 + z * z / 20) / (1 + z * z / 10), z * math.sqrt(0.016 + z * z / 400) / (1 + z * z / 10)
    assert (lo, hi) == pytest.approx((c - h, c + h), abs=1e-12)
    assert Config("periodic", image_every=3).label == "periodic m=3" and Config("hold").family == "paper"


SMALL = dict(n=2, seed=1, sigmas=(0.5,), self_sigmas=(), delays=(0.1,))


@pytest.fixture(scope="module")
def in_process():
    """The small comparison run in this process (``LocalExecutor(1)``), as CSV text."""
    from ebvs_hybrid.analysis.executors import LocalExecutor

    return csv_text(compare("paper-5.1", executor=LocalExecutor(1), **SMALL))


def test_the_cli_writes_the_csv_and_the_page_the_same_with_two_workers(tmp_path, capsys, in_process):
    out = tmp_path / "cmp"
    args = ["compare", "paper-5.1", "--n", "2", "--seed", "1", "--out", str(out), "--sigmas", "0.5"]
    assert main(args + ["--self-sigmas", "", "--delays", "0.1", "--workers", "2"]) == 0
    text = (out / "compare.csv").read_text()
    assert text == in_process  # two worker processes: the same file as in-process, bit for bit
    table = list(csv.DictReader(text.splitlines()))
    assert tuple(table[0]) == COLUMNS and {"strategy", "image_every", "sigma", "t_converge_s"} <= set(COLUMNS)
    assert {r["strategy"] for r in table} >= {"hold", "predict", "odometry", "threshold", "ibvs", "periodic"}
    page = (out / "compare.html").read_text()
    assert "<img" in page and "Verdicts" in page and "threshold σ=0.5" in page
    assert "wrote" in capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == ["compare.csv", "compare.html"]  # no temporary left


def test_a_dask_cluster_gives_the_same_rows(in_process):
    import distributed

    from ebvs_hybrid.analysis.executors import DaskExecutor

    cluster = distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=False,
        dashboard_address=None,  # in-process: no port opened
    )
    try:
        with DaskExecutor(cluster) as ex:
            assert csv_text(compare("paper-5.1", executor=ex, **SMALL)) == in_process
    finally:
        cluster.close()


def test_every_strategy_runs_in_one_task_a_delay_start_by_start():
    from ebvs_hybrid.analysis.compare_tasks import split
    from ebvs_hybrid.scenario.definition import load_scenario

    sc = load_scenario("paper-5.1")
    q0s = np.stack([sc.q0] * 3)
    sizes = {s: [len(t[3]) for t in split(0, sc, s, q0s)] for s in ("hold", "ibvs", "periodic", "self-triggered")}
    assert sizes == {"hold": [3], "ibvs": [3], "periodic": [3], "self-triggered": [3]}  # the image clocks over arrays
    assert [len(t[3]) for t in split(0, sc.replace(delay_s=0.1), "hold", q0s)] == [1, 1, 1]  # a delay: per start


def test_workers_and_scheduler_flags_are_checked(tmp_path, capsys):
    base = ["compare", "paper-5.1", "--n", "2", "--out", str(tmp_path / "x")]
    assert main(base + ["--workers", "0"]) == 2
    assert main(base + ["--workers", "1", "--scheduler", "tcp://127.0.0.1:9"]) == 2
    assert main(base + ["--scheduler", "not an address"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(e.startswith("ebvs: error: --") for e in err) and not (tmp_path / "x").exists()


def test_bad_flags_are_one_line_and_write_nothing(tmp_path, capsys):
    out = tmp_path / "none"
    assert main(["compare", "paper-5.1", "--n", "2", "--out", str(out), "--sigmas", "0.5,nan"]) == 2
    assert capsys.readouterr().err.strip().count("\n") == 0 and not out.exists()
    assert csv_text([]).strip() == ",".join(COLUMNS)
