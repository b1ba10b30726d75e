"""The event camera's stream through the command line: the written events.aedat4 read back
independently by dv-processing's MonoCameraRecording counts the run's events and its size is
the reported bytes; paper-5.2/ibvs against the analytic estimate; a start at the goal is silent."""

import contextlib
import io
import json

import numpy as np
import pytest

from ebvs_hybrid.analysis.dataload import data_load
from ebvs_hybrid.analysis.event_stream import event_camera_metrics
from ebvs_hybrid.cli.main import main
from ebvs_hybrid.engines.api import simulate
from ebvs_hybrid.model.sensor import SensorModel
from ebvs_hybrid.scenario.definition import load_scenario


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def paper_ibvs(tmp_path_factory):
    """paper-5.2/ibvs with the event camera, through `ebvs simulate --json --out`."""
    out = tmp_path_factory.mktemp("ev") / "o"
    buf = io.StringIO()  # no capsys in a module fixture: stdout redirected
    with contextlib.redirect_stdout(buf):
        code = main(
            ["simulate", "paper-5.2", "--strategy", "ibvs", "--engine", "sampled", "--sensor", "event-camera"]
            + ["--json", "--out", str(out)]
        )
    assert code == 0
    return json.loads(buf.getvalue()), out


def test_file_read_back_counts_the_events(paper_ibvs):
    import dv_processing as dv

    m, out = paper_ibvs
    path = out / "events.aedat4"
    assert sorted(p.name for p in out.iterdir()) == ["crossings.csv", "events.aedat4", "metrics.json", "trajectory.csv"]
    rec = dv.io.MonoCameraRecording(str(path))  # an independent reading of the written stream
    n, last = 0, -1
    while rec.isRunning():
        batch = rec.getNextEventBatch()
        if batch is None:
            break
        ts = batch.timestamps()
        assert ts[0] >= last and np.all(np.diff(ts) >= 0)
        last = int(ts[-1])
        n += batch.size()
    assert rec.getEventResolution() == (640, 480)
    assert n == m["event_camera_events"] > 0
    assert m["event_camera_bytes"] == path.stat().st_size
    assert json.loads((out / "metrics.json").read_text())["event_camera_events"] == n
    assert m["tracker_error_px"]["max"] < 4.0 and m["tracker_error_px"]["rms"] < 1.0
    assert m["motion_wakes"] == 0 and m["converged"] is True


def test_bytes_without_out_are_the_same(capsys, paper_ibvs):
    m, _ = paper_ibvs
    code, out, _ = run(
        capsys,
        "simulate",
        "paper-5.2",
        "--strategy",
        "ibvs",
        "--engine",
        "sampled",
        "--sensor",
        "event-camera",
        "--json",
    )
    assert code == 0
    m2 = json.loads(out)
    assert (m2["event_camera_events"], m2["event_camera_bytes"]) == (m["event_camera_events"], m["event_camera_bytes"])


def test_count_near_the_analytic_estimate(paper_ibvs):
    """Within 10 % of 2·D·levels·L (analysis/dataload.py) with D the mean disc diameter of
    the run and levels = ⌊|ln(1 − c)|/C⌋ = 3. The emulation counts fewer (measured 0.93):
    the pixels near a disc's sides, where its edge is oblique, are only partly covered as it
    passes and fire fewer than three levels; and the estimate's D is a mean over the run."""
    sc = load_scenario("paper-5.2").replace(sensor=SensorModel(kind="event-camera"))
    r = simulate(sc, strategy="ibvs", engine="sampled")
    ec = r.extra["event_camera"]
    D = 2 * float(np.nanmean(ec.radius_px))
    est = data_load(r, sc, mark_diameter_px=D, contrast_levels=sc.sensor.edge_levels)["dvs_events"]
    m, _ = paper_ibvs
    assert ec.events_count == m["event_camera_events"]
    assert 0.9 < ec.events_count / est < 1.0


def test_start_at_the_goal_sends_nothing():
    sc = load_scenario("paper-5.2").replace(sensor=SensorModel(kind="event-camera"))
    r = simulate(sc, strategy="predict", engine="sampled", q0=sc.q_star)
    m = event_camera_metrics(r)
    assert r.outcome == "converged" and m["event_camera_events"] == 0 and m["motion_wakes"] == 0


def test_frame_camera_has_no_event_keys(capsys):
    code, out, _ = run(capsys, "simulate", "paper-5.2", "--strategy", "ibvs", "--engine", "sampled", "--json")
    assert code == 0 and "event_camera_events" not in json.loads(out)


def test_table_output_has_the_event_camera_line(capsys):
    code, out, _ = run(
        capsys, "simulate", "moving-target", "--strategy", "odometry", "--engine", "sampled", "--sensor", "event-camera"
    )
    assert code == 0
    assert "converged" in out and "motion wakes" in out.splitlines()[-1]
