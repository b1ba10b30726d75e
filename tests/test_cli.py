"""The `ebvs` command: outputs, exit codes, one-line errors, nothing half-written."""

import json
import os
import subprocess
import sys

import pytest
from helpers import as_from_a_terminal

from ebvs_hybrid.cli.main import main
from ebvs_hybrid.hybrid.metrics import METRIC_KEYS


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_scenarios_json(capsys):
    code, out, _ = run(capsys, "scenarios", "--json")
    assert code == 0
    names = [r["name"] for r in json.loads(out)]
    assert "paper-5.1" in names and "paper-5.2" in names


@pytest.mark.parametrize("engine", ["continuous", "sampled"])
def test_simulate_json_has_exactly_the_metric_keys(capsys, engine):
    code, out, _ = run(capsys, "simulate", "paper-5.2", "--strategy", "predict", "--engine", engine, "--json")
    assert code == 0
    m = json.loads(out)
    assert tuple(m) == METRIC_KEYS
    assert m["converged"] is True and m["n_events"] == 2 and m["off_intervals"] == 1
    assert set(m["time_in_mode"]) == {"ON", "OFF_HOLD", "OFF_PREDICT", "OFF_ODOMETRY"}
    assert set(m["events"][0]) == {"t", "j", "feature", "region", "direction", "event"} and m["events"][0]["event"]


def test_export_is_accepted_unchanged(capsys, tmp_path):
    code, out, _ = run(capsys, "scenario", "export", "paper-5.1")
    assert code == 0
    p = tmp_path / "s.toml"
    p.write_text(out)
    code, out2, _ = run(capsys, "simulate", str(p), "--strategy", "hold", "--engine", "sampled", "--json")
    code_ref, out_ref, _ = run(capsys, "simulate", "paper-5.1", "--strategy", "hold", "--engine", "sampled", "--json")
    assert code == code_ref == 0
    assert json.loads(out2) == json.loads(out_ref)


def test_out_dir_files(capsys, tmp_path):
    code, _, _ = run(
        capsys, "simulate", "paper-5.1", "--strategy", "hold", "--engine", "sampled", "--out", str(tmp_path / "o")
    )
    assert code == 0
    files = sorted(p.name for p in (tmp_path / "o").iterdir())
    assert files == ["crossings.csv", "metrics.json", "trajectory.csv"]
    rows = (tmp_path / "o" / "crossings.csv").read_text().splitlines()
    m = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert len(rows) - 1 == m["n_crossings"]


BAD = [
    ("simulate", "paper-5.1", "--strategy", "teleport"),
    ("simulate", "paper-5.1", "--engine", "quantum"),
    ("simulate", "no-such-scenario"),
    ("simulate", "/does/not/exist.toml"),
    ("scenario", "export", "paper-9"),
    ("frobnicate",),
    (),
]


@pytest.mark.parametrize("argv", BAD)
def test_bad_input_is_one_line_exit_2(capsys, argv):
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert out == ""
    assert len(err.strip().splitlines()) == 1 and err.startswith("ebvs: error: ")
    assert "Traceback" not in err


def test_bad_scenario_file_writes_nothing(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[control]\nlambda = -3\n')
    code, _, err = run(capsys, "simulate", str(bad), "--out", str(tmp_path / "o"))
    assert code == 2 and not (tmp_path / "o").exists()
    assert len(err.strip().splitlines()) == 1


def test_console_script_exit_status(tmp_path):
    """The installed `ebvs` entry point returns status 2 and no traceback on bad input."""
    exe = [sys.executable, "-m", "ebvs_hybrid.cli.main"]
    p = subprocess.run(exe + ["simulate", "paper-5.1", "--strategy", "x"], capture_output=True, text=True)
    assert p.returncode == 2 and "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1


def test_zeno_edge_chatters_without_dwell_and_completes_with_defaults(capsys):
    code, out, _ = run(capsys, "simulate", "zeno-edge", "--min-dwell", "0", "--json")
    z = json.loads(out)
    assert code == 0 and z["strategy"] == "hold" and z["outcome"] == "zeno" and z["t_final"] < 5
    code, out, _ = run(capsys, "simulate", "zeno-edge", "--json")
    d = json.loads(out)
    assert code == 0 and d["outcome"] == "converged"
    code, out, _ = run(capsys, "simulate", "zeno-edge", "--min-dwell", "0", "--hysteresis", "5", "--json")
    assert json.loads(out)["outcome"] == "converged"


@pytest.mark.parametrize(
    "flag,value", [("--min-dwell", "-1"), ("--min-dwell", "nan"), ("--hysteresis", "abc"), ("--hysteresis", "1e9")]
)
def test_bad_hybrid_flags(capsys, flag, value):
    code, out, err = run(capsys, "simulate", "zeno-edge", flag, value)
    assert code == 2 and err.startswith(f"ebvs: error: {flag}") and len(err.strip().splitlines()) == 1


def test_diagnostics_flag_adds_the_prediction_error(capsys):
    code, out, _ = run(
        capsys, "simulate", "paper-5.2", "--strategy", "odometry", "--engine", "sampled", "--json", "--diagnostics"
    )
    m = json.loads(out)
    assert code == 0 and tuple(m)[:-1] == METRIC_KEYS and m["diagnostics"]["prediction_error_px"] < 1e-6


def test_hold_frame_and_prediction_path_flags(capsys):
    """--hold-frame and --prediction-path reach the run; --diagnostics reports the blind
    path's deviation from its chord (0 for the predicted camera on camera-line)."""
    code, out, _ = run(
        capsys,
        "simulate",
        "paper-5.2",
        "--prediction-path",
        "camera-line",
        "--engine",
        "sampled",
        "--json",
        "--diagnostics",
    )
    d = json.loads(out)["diagnostics"]
    assert code == 0 and d["predicted_path_deviation_mm"] < 1e-6 and d["max_chord_deviation_mm"] > 0
    code, out, _ = run(capsys, "simulate", "paper-5.2", "--engine", "sampled", "--json", "--diagnostics")
    assert json.loads(out)["diagnostics"]["predicted_path_deviation_mm"] > 1.0
    res = {}
    for frame in ("camera", "base"):
        code, out, _ = run(
            capsys,
            "simulate",
            "paper-5.1",
            "--strategy",
            "hold",
            "--hold-frame",
            frame,
            "--engine",
            "sampled",
            "--json",
        )
        res[frame] = json.loads(out)["events"]
    assert res["camera"] != res["base"]
    code, out, err = run(capsys, "simulate", "paper-5.1", "--hold-frame", "world")
    assert code == 2 and "--hold-frame" in err and len(err.strip().splitlines()) == 1


# ------------------------------------------------------------------ issue 12: all files or none
@pytest.fixture
def small_tmpfs(tmp_path):
    """A 256 KiB tmpfs (where the machine lets this process mount one): a real full disk."""
    d = tmp_path / "small"
    d.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(d)], capture_output=True).returncode:
        pytest.skip("no tmpfs can be mounted here")
    try:
        yield d
    finally:
        subprocess.run(["umount", "-l", str(d)], check=False)


def simulate_out(capsys, out, strategy="hold"):
    return run(capsys, "simulate", "paper-5.1", "--strategy", strategy, "--engine", "sampled", "--out", str(out))


def test_simulate_out_on_a_full_disk_leaves_the_older_run_whole(capsys, small_tmpfs):
    out = small_tmpfs / "run"
    assert simulate_out(capsys, out)[0] == 0  # a short run fits
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    filler = small_tmpfs / "filler"
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT)
    try:  # fill the disk, then free two pages: room for a new metrics.json, not for its trajectory
        while os.write(fd, b"\0" * 4096):
            pass
    except OSError:
        pass
    finally:
        os.truncate(filler, max(0, os.path.getsize(filler) - 8192))
        os.close(fd)
    code, _, err = simulate_out(capsys, out, "ibvs")  # another run, which cannot be written whole
    assert code == 2 and err.startswith("ebvs: error: ") and len(err.splitlines()) == 1
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # no new metrics.json beside old files


def test_simulate_out_interrupted_mid_write_changes_nothing(capsys, tmp_path, monkeypatch):
    from ebvs_hybrid.cli import commands

    out = tmp_path / "run"
    assert simulate_out(capsys, out)[0] == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def killed(r):
        raise KeyboardInterrupt  # as Ctrl-C after metrics.json and before the trajectory

    monkeypatch.setattr(commands, "trajectory_csv", killed)
    assert simulate_out(capsys, out, "ibvs")[0] == 130
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_reproduce_interrupted_leaves_the_directory_as_it_was(capsys, tmp_path, monkeypatch):
    import ebvs_hybrid.report.reproduce as rep

    out = tmp_path / "rep"
    out.mkdir()
    (out / "report.html").write_text("the last complete report")

    def partial(stage, **kw):
        (stage / "fig1.png").write_bytes(b"png")  # figures written, then Ctrl-C before report.html
        raise KeyboardInterrupt

    monkeypatch.setattr(rep, "reproduce", partial)
    assert run(capsys, "reproduce", "--out", str(out))[0] == 130
    assert sorted(p.name for p in out.iterdir()) == ["report.html"]
    assert (out / "report.html").read_text() == "the last complete report"

    def complete(stage, **kw):
        (stage / "fig1.png").write_bytes(b"png")
        (stage / "report.html").write_text("new")
        return stage / "report.html"

    monkeypatch.setattr(rep, "reproduce", complete)
    code, printed, _ = run(capsys, "reproduce", "--out", str(out))
    assert code == 0 and printed.strip() == str(out / "report.html")
    assert sorted(p.name for p in out.iterdir()) == ["fig1.png", "report.html"]


# ------------------------------------------------------------------- issue 12: messages that help
def test_names_from_files_reach_the_terminal_escaped(capsys, tmp_path):
    from ebvs_hybrid.scenario.definition import load_scenario, scenario_to_toml

    text = scenario_to_toml(load_scenario("paper-5.2")).replace('name = "paper-5.2"', 'name = "x\\u001b[2J\\u202ey"')
    f = tmp_path / "esc.toml"
    f.write_text(text)
    code, out, _ = run(capsys, "simulate", str(f), "--engine", "sampled")
    assert code == 0 and "\x1b" not in out and "\u202e" not in out and "x\\x1b[2J\\u202ey" in out


def test_noise_seeds_stay_integers(capsys):
    big = 2**53 + 1  # float(big) == float(2**53): they must not give the same noise
    runs = []
    for seed in (big, big - 1):
        code, out, _ = run(
            capsys,
            "simulate",
            "paper-5.2",
            "--engine",
            "sampled",
            "--pixel-noise",
            "2",
            "--noise-seed",
            str(seed),
            "--json",
        )
        assert code == 0
        runs.append(json.loads(out)["final_error_px"])
    assert runs[0] != runs[1]
    code, _, err = run(capsys, "simulate", "paper-5.2", "--noise-seed", "1e3")
    assert code == 2 and "--noise-seed" in err and "integer" in err


def test_a_quoted_dotted_key_is_explained(capsys, tmp_path):
    from ebvs_hybrid.scenario.definition import load_scenario, scenario_to_toml

    f = tmp_path / "dotted.toml"
    f.write_text('"control.lambda" = 0.2\n' + scenario_to_toml(load_scenario("paper-5.2")))
    code, _, err = run(capsys, "simulate", str(f))
    assert code == 2 and "'control.lambda'" in err and "lambda under [control]" in err and len(err.splitlines()) == 1


@pytest.mark.parametrize("workers", ["1", "2"])
def test_ctrl_c_mid_sweep_exits_130_in_one_line_and_keeps_the_journal(tmp_path, workers):
    """A real Ctrl-C (SIGINT to the command's process group, as a terminal sends it) once the
    sweep has said it finished a run: status 130, one line after the progress lines, no
    traceback, no output file, the journal kept for --resume."""
    import signal
    import time

    out = tmp_path / "s.csv"
    argv = ["sweep", "paper-5.2", "--strategies", "predict-fov,hold", "--n", "6", "--engine", "continuous"]
    argv += ["--workers", workers, "--out", str(out)]
    code = "import sys; from ebvs_hybrid.cli.main import main; sys.exit(main(sys.argv[1:]))"
    env = {**os.environ, "EBVS_PROGRESS_INTERVAL": "0.01"}
    p = subprocess.Popen(
        [sys.executable, "-c", code, *argv],
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        start_new_session=True,
        preexec_fn=as_from_a_terminal,
    )
    first = p.stderr.readline()  # the first progress line: a run is done, the others are running
    assert first.startswith("sweep paper-5.2: "), first
    time.sleep(0.3)
    os.killpg(p.pid, signal.SIGINT)
    rest = p.stderr.read()
    assert p.wait(timeout=120) == 130, rest
    assert rest.splitlines()[-1] == "ebvs: interrupted" and "Traceback" not in rest
    assert all(line.startswith("sweep paper-5.2: ") for line in rest.splitlines()[:-1]), rest
    assert not out.exists() and (tmp_path / "s.csv.partial.csv").exists()
