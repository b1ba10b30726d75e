"""ebvs_hybrid.report.study: the sweep HTML report and the Wilson interval."""

import base64
import io
import math
import re

import matplotlib.image as mpimg
import pytest

from ebvs_hybrid.analysis.sweep import COLUMNS, DQ_COLUMNS, LocalExecutor, sweep, write_results
from ebvs_hybrid.cli import main as cli
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.report.study import build_report, write_report

PNG = b"\x89PNG\r\n\x1a\n"
SECTIONS = ["convergence", "success-rate", "basin", "outcomes", "events", "images-saved", "visibility", "lost-features"]


@pytest.fixture(scope="module")
def sweep_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("study") / "small.parquet"
    sweep("paper-5.1", 8, 1, ["ibvs", "hold", "predict"], out, LocalExecutor(workers=1), progress=False)
    return out


def images(text):
    return re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', text)


def test_report_has_the_sections_and_embedded_images(sweep_file, tmp_path):
    out = write_report(sweep_file, tmp_path / "report.html")
    text = out.read_text(encoding="utf-8")
    for sec in SECTIONS:
        assert f'id="{sec}"' in text
    for phrase in (
        "Wilson",
        "feature_left_image",
        "min_border_margin_px",
        "n_events",
        "off_intervals",
        "min_inter_event_time",
        "images_processed(ibvs)",
    ):
        assert phrase in text
    imgs = images(text)
    assert len(imgs) >= 7
    assert all(base64.b64decode(b)[:8] == PNG for b in imgs)
    for b in imgs:  # decodable, at least 1200 px wide (readable in a 1250 px page)
        assert mpimg.imread(io.BytesIO(base64.b64decode(b)), format="png").shape[1] >= 1200
    plain = re.sub(r"<[^>]+>", " ", re.sub(r'src="data:[^"]*"', "", text))
    for bad in (r"\bnan\b", r"\bNone\b", r"\(none\)", r"\w\(s\)"):
        assert not re.search(bad, plain), bad
    assert "http://" not in text and "https://" not in text  # self-contained
    assert [p.name for p in tmp_path.iterdir()] == ["report.html"]


def test_cli_report(sweep_file, tmp_path, capsys):
    out = tmp_path / "r.html"
    assert cli.main(["report", str(sweep_file), "--out", str(out)]) == 0
    assert out.read_text().startswith("<!DOCTYPE html>")
    assert capsys.readouterr().err.startswith("report: ")  # no terminal: the step is named on stderr
    assert cli.main(["report", str(sweep_file), "--out", str(out), "--quiet"]) == 0
    assert capsys.readouterr().err == ""
    assert cli.main(["report", str(sweep_file), "--out", str(tmp_path / "r.pdf")]) == 2
    assert cli.main(["report", str(tmp_path / "missing.csv"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(e.startswith("ebvs: error:") for e in err)


def _row(run, strategy, outcome, dq=1.0, images=50):
    ok = outcome == "converged"
    invalid = outcome == "invalid_start"
    r = dict(
        run=run,
        strategy=strategy,
        converged=ok,
        outcome=outcome,
        n_events=None if invalid else 2,
        off_intervals=None if invalid else 1,
        images_processed=None if invalid else images,
        t_converge=2.0 if ok else math.nan,
        final_error_px=math.nan if invalid else 0.4,
        min_border_margin_px=math.nan if invalid else 30.0,
        min_inter_event_time=math.nan,
    )
    r.update({c: dq * (j + 1) / 7 for j, c in enumerate(DQ_COLUMNS)})
    r["dq_norm_deg"] = dq
    r["invalid_reason"] = f"joint 2 at {91 + run}.5° beyond [-91, 91]°" if invalid else ""
    return {c: r.get(c, math.nan) for c in COLUMNS}  # the robustness columns NaN


def test_report_without_ibvs_or_with_only_invalid_starts(tmp_path):
    rows = [_row(i, "predict", "converged" if i % 2 else "feature_left_image", dq=i + 1.0) for i in range(5)]
    text = build_report(rows)
    assert "nothing to compare with" in text and len(images(text)) >= 6
    rows = [_row(i, s, "invalid_start") for i in range(3) for s in ("ibvs", "hold")]
    write_results(rows, tmp_path / "inv.csv")
    text = write_report(tmp_path / "inv.csv", tmp_path / "inv.html").read_text()
    assert "invalid_start" in text
    # each rejected start once, with the sweep's reason
    assert [f"joint 2 at {91 + i}.5° beyond [-91, 91]°" in text for i in range(3)] == [True] * 3
    assert text.count("joint 2 at 91.5°") == 1
    with pytest.raises(ModelError):
        build_report([])


def test_images_saved_matched_by_run():
    rows = []
    for i in range(4):
        rows += [_row(i, "ibvs", "converged", images=60), _row(i, "predict", "converged", images=45 + i)]
    text = build_report(rows)
    # differences 15, 14, 13, 12: mean 13.5
    assert "<td>13.5</td>" in text


def _section(text, sec_id):
    return text.split(f'id="{sec_id}"', 1)[1]


def test_specs_section_without_robustness_says_how_to_get_it():
    text = build_report([_row(i, "hold", "converged") for i in range(3)])
    sec = _section(text, "specs")
    assert "run without <code>--specs</code>" in sec and "<table" not in sec and "<img" not in sec


def test_specs_section_shows_the_robustness_over_the_sweep():
    """Issue 15.4: per spec and strategy the share satisfied, the median and least ρ and the
    least robust run, and a figure of ρ per strategy."""
    rows = []
    for i in range(6):
        for s, rho in (("hold", 10.0 - 5 * i), ("predict", 3.0 + i)):
            r = _row(i, s, "converged")
            r.update({c: rho for c in COLUMNS if c.startswith("robustness_")})
            rows.append(r)
    rows.append(_row(6, "hold", "invalid_start"))  # an invalid start is left out
    sec = _section(build_report(rows), "specs")
    assert len(images(sec)) == 1
    table = re.search(r'<table class="specs">(.*?)</table>', sec, re.S).group(1)
    cells = [re.findall(r"<td>(.*?)</td>", tr) for tr in re.findall(r"<tr>(.*?)</tr>", table)]
    by = {(c[0], c[1]): c[2:] for c in cells if c}
    # hold: ρ = 10, 5, 0, -5, -10, -15: 3 of 6 satisfied (ρ ≥ 0), median -2.5, least -15 at run 5
    assert by[("visible", "hold")] == ["6", "50.0%", "-2.5", "-15", "5"]
    assert by[("in_front", "predict")] == ["6", "100.0%", "5.5", "3", "0"]


TEX = r"s$\frac{t$_u^v"  # a registered strategy name that mathtext could not parse


@pytest.fixture
def tex_strategy():
    from ebvs_hybrid.hybrid.modes import Mode, Strategy
    from ebvs_hybrid.hybrid.strategies import REGISTRY, StrategyPlugin, register

    register(StrategyPlugin(TEX, Mode.OFF_HOLD, TEX, "tab:olive"))
    yield TEX
    REGISTRY.pop(TEX)
    Strategy._members.pop(TEX)
    delattr(Strategy, TEX.upper())


def test_a_strategy_named_with_tex_specials_reaches_every_figure_literally(tex_strategy, tmp_path):
    rows = []
    for i in range(6):
        rows += [_row(i, "ibvs", "converged", dq=i + 1.0), _row(i, TEX, "feature_left_image", dq=i + 1.0)]
    for r in rows:  # robustness values: the specs figure draws the strategy too
        r["robustness_visible"] = 1.0 - r["run"]
    write_results(rows, tmp_path / "tex.csv")
    text = write_report(tmp_path / "tex.csv", tmp_path / "tex.html").read_text()  # drawn: no parse error
    assert len(images(text)) >= 8 and "s$\\frac{t$_u^v" in text
