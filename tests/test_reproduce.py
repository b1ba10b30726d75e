"""ebvs_hybrid.report.reproduce.reproduce and the `ebvs reproduce` command (sampled engine: fast)."""

import contextlib
import csv
import functools
import io
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import pytest

import ebvs_hybrid
from ebvs_hybrid.analysis.sweep import read_results
from ebvs_hybrid.cli import main as cli
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.report import reproduce as report_module
from ebvs_hybrid.report.reproduce import ROBUSTNESS_COLUMNS, reproduce, robustness_rows

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
EXPERIMENTS = ("paper-5.1", "paper-5.2")
STRATEGIES = tuple(s.value for s in ebvs_hybrid.Strategy)
# The sweep, robustness and falsification sections study the strategies of the array path: all
STUDIED = STRATEGIES
# A tiny report: the sections beyond the paper with the fewest runs that still show them.
TINY = dict(
    sweep_runs=2,
    sweep_scenarios=("paper-5.2",),
    robustness_runs=1,
    noise_levels=(0.0, 2.0),
    focal_errors=(0.0, 0.1),
    falsify_budget=10,
    compare_runs=2,
    basin=(3, 25.0, (2, 4)),
    event_camera=("paper-5.2", ("ibvs",), ("predict",)),
)


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """The tiny report made by ``ebvs reproduce --out <dir> --engine sampled``, the command
    calling a ``reproduce`` that passes TINY on: ``(out, exit code, printed line)``."""
    out = tmp_path_factory.mktemp("reproduce") / "rep"
    printed = io.StringIO()
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(printed):
        mp.setattr(report_module, "reproduce", functools.partial(reproduce, **TINY))
        code = cli.main(["reproduce", "--out", str(out), "--engine", "sampled"])
    return out, code, printed.getvalue().strip()


@pytest.fixture(scope="module")
def report(cli_run):
    out, _, printed = cli_run
    path = Path(printed)
    return out, path, path.read_text(encoding="utf-8")


def _section(html, name):
    m = re.search(rf'<section id="{re.escape(name)}">(.*?)</section>', html, re.S)
    assert m, name
    return m.group(1)


def test_report_exists_and_is_self_contained(report):
    out, path, html = report
    assert path == out / "report.html" and path.is_file()
    assert html.startswith("<!DOCTYPE html>") and html.rstrip().endswith("</html>")
    # No external assets: every image is a data URI, no links to files or the web.
    srcs = re.findall(r'src="([^"]*)"', html)
    assert srcs and all(s.startswith("data:image/png;base64,") for s in srcs)
    assert "<link" not in html and "<script" not in html
    assert "Deviations" in html and "design_initial_poses.py" in html
    assert not list(out.glob(".*")), "temporary files left behind"


def test_report_embeds_figures_per_experiment_and_strategy(report):
    _, _, html = report
    for name in EXPERIMENTS:
        sec = _section(html, name)
        assert f'id="{name}_trajectory3d"' in sec
        for s in STRATEGIES:
            for kind in ("image", "velocity"):
                m = re.search(rf'<img id="{name}_{s}_{kind}" [^>]*src="data:image/png;base64,([A-Za-z0-9+/=]+)"', sec)
                assert m, (name, s, kind)
                assert len(m.group(1)) > 1000


def test_report_tables_list_every_strategy(report):
    _, _, html = report
    for name in EXPERIMENTS:
        sec = _section(html, name)
        table = re.search(r'<table class="results">(.*?)</table>', sec, re.S).group(1)
        for s in STRATEGIES:
            assert f'<tr class="strategy-{s}">' in table
        for head in ("outcome", "events (n)", "OFF intervals", "images processed", "time to converge", "final error"):
            assert head in table
        assert "E1: t=" in table


def test_pngs_exist_and_are_valid(report):
    out, _, _ = report
    expected = (
        [f"{n}_{k}.png" for n in EXPERIMENTS for k in ("trajectory3d", "visibility")]
        + [f"{n}_{s}_{k}.png" for n in EXPERIMENTS for s in STRATEGIES for k in ("image", "velocity", "joint_rates")]
        + ["moving-target_motion.png", "moving-target_predict_image.png"]
        # Fig. 9 zooms on the OFF spans: drawn for each run that has one
        + [
            f"{n}_{s}_fig9.png"
            for n in EXPERIMENTS
            for s in STRATEGIES
            if ebvs_hybrid.simulate(n, strategy=s, engine="sampled").metrics["off_intervals"]
        ]
        + ["paper-5.1_hold_hybrid_time.png", "paper-5.2_predict_hybrid_time.png"]
        + [f"compare_{n}.png" for n in EXPERIMENTS]
        + [f"basin_{n}_{s}.png" for n, own in zip(EXPERIMENTS, ("hold", "predict")) for s in ("ibvs", own)]
        + [f"events_paper-5.2_predict_{k}.png" for k in ("rate", "accumulated")]
        + ["events_moving-target_predict_rate.png"]
    )
    for f in expected:
        data = (out / f).read_bytes()
        assert data[:8] == PNG_SIGNATURE, f
    assert sorted(p.name for p in out.glob("*.png")) == sorted(expected)


def test_every_embedded_image_decodes_and_the_text_has_no_missing_values(report):
    """Every <img> is a PNG that decodes (matplotlib's reader), and no table or caption says
    nan, None or (none)."""
    import base64
    import io

    import matplotlib.image as mpimg

    _, _, html = report
    blobs = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', html)
    assert len(blobs) > 30
    for b in blobs:
        img = mpimg.imread(io.BytesIO(base64.b64decode(b)), format="png")
        assert img.shape[1] >= 1200 and img.shape[0] > 100
    text = re.sub(r"<[^>]+>", " ", re.sub(r'src="data:[^"]*"', "", html))
    for bad in (r"\bnan\b", r"\bNone\b", r"\(none\)", r"\b1 events\b", r"\b1 intervals\b", r"\w\(s\)"):
        assert not re.search(bad, text), bad


def test_trigger_section_states_n_and_seed_and_its_rows_are_compares(report):
    from ebvs_hybrid.analysis.compare import compare, csv_text, verdicts

    out, _, html = report
    sec = _section(html, "triggers")
    assert "2 perturbed starts per scenario, seed 0" in sec
    for name in EXPERIMENTS:
        rows = compare(name, 2, 0, delays=())  # ebvs compare's rows for the same N and seed
        assert (out / f"compare_{name}.csv").read_text() == csv_text(rows)
        part = sec.split(f'id="triggers-{name}"')[1].split('id="triggers-')[0]
        assert f'id="compare_{name}"' in part  # the Pareto figure
        table = re.search(r'<table class="results configurations">(.*?)</table>', part, re.S).group(1)
        cells = [re.findall(r"<td>([^<]*)</td>", tr) for tr in re.findall(r"<tr>(<td>.*?)</tr>", table)]
        assert [c[3] for c in cells] == [r["label"] for r in rows]  # the columns of COLUMNS
        assert [float(c[6]) for c in cells] == pytest.approx(
            [r["images_processed"] for r in rows], rel=5e-3
        )  # 3 digits shown
        verdict = re.search(r'<table class="results verdicts">(.*?)</table>', part, re.S).group(1)
        assert [v["verdict"] for v in verdicts(rows)] == re.findall(r"class='(\w+)'>", verdict)


def test_runs_at_hand_are_taken_not_run_again():
    # ebvs demo hands the report its continuous runs; a strategy not given is run.
    from tqdm import tqdm

    sc = ebvs_hybrid.load_scenario("paper-5.2")
    given = ebvs_hybrid.simulate(sc, strategy="hold", engine="sampled")
    with tqdm(disable=True) as bar:
        got = report_module._run_all(sc, ["hold", "ibvs"], "sampled", bar, {"hold": given})
    alone = ebvs_hybrid.simulate(sc, "ibvs", engine="sampled")
    assert got["hold"] is given and (got["ibvs"].t_final, got["ibvs"].images_processed) == (
        alone.t_final,
        alone.images_processed,
    )


def test_the_robustness_grid_takes_the_scenarios_own_run_when_given():
    own = {"hold": ebvs_hybrid.simulate("paper-5.2", strategy="hold", engine="sampled")}
    args = ("paper-5.2", (0.0, 1.0), (0.0,), 1, ["hold"])
    with_own, alone = robustness_rows(*args, given=own), robustness_rows(*args)
    assert str(with_own) == str(alone)  # the same rows, NaN included
    assert with_own[0]["t_converge"] == own["hold"].t_final and with_own[0]["pixel_noise_px"] == 0.0


def test_cli_reproduce(cli_run):
    # The command's plumbing: the module's report is the command's (the fixture), whose
    # sections the other tests check.
    out, code, printed = cli_run
    assert code == 0
    assert printed == str(out / "report.html")
    assert (out / "report.html").is_file()


def test_cli_reproduce_rejects_a_file_as_out(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert cli.main(["reproduce", "--out", str(f), "--engine", "sampled"]) == 2
    assert "--out" in capsys.readouterr().err


# ------------------------------------------------------------------ beyond the paper
def _rows(table_html):
    """{row class: [cell texts]} of one results table."""
    rows = {}
    for klass, body in re.findall(r'<tr class="([^"]+)">(.*?)</tr>', table_html, re.S):
        rows[klass] = [re.sub(r"<[^>]+>", " ", c).strip() for c in re.findall(r"<td>(.*?)</td>", body, re.S)]
    return rows


def _tables(sec, cls):
    return re.findall(rf'<table class="results {cls}">(.*?)</table>', sec, re.S)


def test_comparison_section_lists_every_strategy_with_its_data_load(report):
    _, _, html = report
    sec = _section(html, "comparison")
    tables = _tables(sec, "comparison")
    assert len(tables) == len(EXPERIMENTS)
    for name in EXPERIMENTS:
        assert f'id="comparison-{name}"' in sec
    for table in tables:
        for head in (
            "outcome",
            "events",
            "OFF intervals",
            "images processed",
            "time to converge",
            "final error",
            "min border margin",
            "prediction error",
            "frame camera [MB]",
            "event camera [MB]",
        ):
            assert head in table
        rows = _rows(table)
        assert set(rows) == {f"strategy-{s}" for s in STRATEGIES}
        ibvs = rows["strategy-ibvs"]
        frames = int(ibvs[4].split("/")[1])
        assert float(ibvs[9]) == pytest.approx(frames * 640 * 480 / 1e6, abs=0.01)  # every frame, 1 byte/px
        for cells in rows.values():
            assert cells[1] == "converged"
            assert 0 < float(cells[10]) < float(cells[9]) / 10  # the event camera sends far less
        # Event-based strategies send fewer frame bytes than classical IBVS.
        assert float(rows["strategy-predict"][9]) < float(ibvs[9])
        assert ibvs[8] == "—" and rows["strategy-hold"][8] == "—" and float(rows["strategy-predict"][8]) > 0


def test_the_studied_strategies_are_those_of_the_array_path():
    from ebvs_hybrid.engines.sampled.batch import runs_start_by_start
    from ebvs_hybrid.scenario.definition import load_scenario

    sc = load_scenario("paper-5.1")
    assert tuple(s for s in STRATEGIES if not runs_start_by_start(sc, s)) == STUDIED
    assert report_module.array_path_strategies(STRATEGIES) == list(STUDIED)


def test_sweep_section_and_file(report):
    out, _, html = report
    sec = _section(html, "sweep")
    (table,) = _tables(sec, "sweep")
    assert set(_rows(table)) == {f"strategy-{s}" for s in STUDIED}
    assert "converged (valid starts)" in table and "invalid starts" in table
    rows = read_results(out / "sweep_paper-5.2.csv")
    assert len(rows) == TINY["sweep_runs"] * len(STUDIED)
    assert not (out / "sweep_paper-5.1.csv").exists()


def test_robustness_section_and_file(report):
    out, _, html = report
    sec = _section(html, "robustness")
    (summary,) = _tables(sec, "robustness-summary")
    (detail,) = _tables(sec, "robustness")
    assert set(_rows(summary)) == {f"strategy-{s}" for s in STUDIED}
    conditions = _rows(detail)
    assert len(conditions) == len(TINY["noise_levels"]) * len(TINY["focal_errors"])
    assert conditions["condition-2-0.1"][:2] == ["2", "+10 %"]
    assert all(len(c) == 2 + len(STUDIED) and re.match(r"^\d+/\d+", c[2]) for c in conditions.values())
    with open(out / "robustness_paper-5.2.csv", newline="") as fh:
        lines = list(csv.DictReader(fh))
    assert tuple(lines[0]) == ROBUSTNESS_COLUMNS
    assert len(lines) == len(conditions) * len(STUDIED)
    assert {(float(r["pixel_noise_px"]), float(r["focal_error"])) for r in lines} == {
        (0, 0),
        (0, 0.1),
        (2, 0),
        (2, 0.1),
    }


def test_basin_section_and_files(report):
    out, _, html = report
    sec = _section(html, "basin-map")
    for exp, own in (("paper-5.1", "hold"), ("paper-5.2", "predict")):
        for s in ("ibvs", own):
            assert f'id="basin_{exp}_{s}"' in sec and (out / f"basin_{exp}_{s}.png").read_bytes().startswith(
                PNG_SIGNATURE
            )
        with open(out / f"basin_{exp}.csv") as fh:
            assert len(list(csv.DictReader(fh))) == 2 * 9
    assert "--grid 3" in sec


def test_moving_target_section(report):
    _, _, html = report
    sec = _section(html, "moving-target")
    (table,) = _tables(sec, "moving")
    rows = _rows(table)
    assert set(rows) == {f"strategy-{s}" for s in STRATEGIES}
    # The documented outcomes (models/scenarios/moving-target.toml).
    for s, outcome in {
        "ibvs": "converged",
        "hold": "converged",
        "predict": "local_minimum",
        "odometry": "local_minimum",
    }.items():
        assert rows[f"strategy-{s}"][1] == outcome
    assert float(rows["strategy-predict"][7]) > 40 and float(rows["strategy-odometry"][7]) > 40
    assert "bounces once off the wall" in sec and 'id="moving-target_motion"' in sec


def test_reproduce_rejects_bad_sizes(tmp_path):
    with pytest.raises(ModelError, match="^sweep_runs: got -1"):
        reproduce(tmp_path, engine="sampled", sweep_runs=-1)
    with pytest.raises(ModelError, match="^robustness_runs: got 1.5"):
        reproduce(tmp_path, engine="sampled", robustness_runs=1.5)
    with pytest.raises(ModelError, match="^basin grid: got 1"):
        reproduce(tmp_path, engine="sampled", basin=(1, 25.0, (2, 4)))


def test_robustness_rows_apply_the_uncertainty():
    rows = robustness_rows("paper-5.2", noise_levels=(0.0, 1.0), focal_errors=(0.1,), runs=1, strategies=["ibvs"])
    assert [(r["pixel_noise_px"], r["focal_error"], r["run"], r["strategy"]) for r in rows] == [
        (0.0, 0.1, 0, "ibvs"),
        (1.0, 0.1, 0, "ibvs"),
    ]
    assert all(tuple(r) == ROBUSTNESS_COLUMNS for r in rows)
    # The noise changes the run (a different path, so a different end).
    assert rows[0]["final_error_px"] != rows[1]["final_error_px"]


def test_falsification_section_states_its_budget_and_its_starts_reproduce(report):
    """Issue 15.4: the least robust start per strategy, the budget on the page, and each
    start written as a scenario whose run gives the robustness the page states."""
    from ebvs_hybrid.analysis.specs import check
    from ebvs_hybrid.scenario.definition import load_scenario
    from ebvs_hybrid.scenario.spec_grammar import resolve_specs

    out, _, html = report
    sec = _section(html, "falsification")
    assert "Budget: 10 runs per strategy" in sec and "CMA-ES" in sec
    rows = _rows(re.search(r'<table class="results falsification">(.*?)</table>', sec, re.S).group(1))
    assert sorted(rows) == sorted(f"strategy-{s}" for s in STUDIED)
    for s in ("hold", "ibvs"):
        stated = float(re.search(r"ρ = (-?[\d.e+-]+)", rows[f"strategy-{s}"][1]).group(1))
        sc = load_scenario(str(out / f"falsified_paper-5.1_{s}.toml"))
        r = ebvs_hybrid.simulate(sc, strategy=s, engine="sampled")
        rho = check(r, sc, resolve_specs(sc, ["visible"], "spec"))[0]["robustness"]
        assert rho == pytest.approx(stated, rel=1e-3, abs=1e-3)  # the page shows 4 digits
        assert (rho < 0) == ("violated" in rows[f"strategy-{s}"][1])


def test_event_camera_section_measures_the_data_load_and_the_wake(report):
    """Issue 21.5: the three channels per strategy with the analytic estimate and their ratio,
    the moving target woken by the event camera, and the figures embedded and written."""
    from ebvs_hybrid.analysis.event_load import event_load_row

    out, _, html = report
    sec = _section(html, "event-camera")
    row = event_load_row("paper-5.2", "ibvs")  # recomputed: the table must show these numbers
    assert f"<td>{row['event_camera_events']}</td>" in sec
    assert f"<td>{row['events_ratio']:.3f}</td>" in sec
    assert sec.count('class="strategy-') == 2  # ibvs and the seed's predict
    wake = re.search(r'<tr class="wake-predict">(.*?)</tr>', sec, re.S).group(1)
    cells = re.findall(r"<td>(.*?)</td>", wake)
    assert cells[1] == "local_minimum" and cells[3] == "converged" and int(cells[5]) >= 1, cells
    for png in (
        "events_paper-5.2_predict_rate",
        "events_paper-5.2_predict_accumulated",
        "events_moving-target_predict_rate",
    ):
        assert f'id="{png}"' in sec
        assert (out / f"{png}.png").read_bytes().startswith(PNG_SIGNATURE)
