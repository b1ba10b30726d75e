"""ebvs_hybrid.report.reproduce and the `ebvs reproduce` command (sampled engine: fast)."""

import re

import matplotlib

matplotlib.use("Agg")

import pytest  # noqa: E402

import ebvs_hybrid  # noqa: E402
from ebvs_hybrid import cli  # noqa: E402
from ebvs_hybrid.report import reproduce  # noqa: E402

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
EXPERIMENTS = ("paper-5.1", "paper-5.2")
STRATEGIES = tuple(s.value for s in ebvs_hybrid.Strategy)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    path = reproduce(out, engine="sampled")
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
    expected = [f"{n}_{k}.png" for n in EXPERIMENTS for k in ("trajectory3d", "visibility")] + [
        f"{n}_{s}_{k}.png" for n in EXPERIMENTS for s in STRATEGIES for k in ("image", "velocity")
    ]
    for f in expected:
        data = (out / f).read_bytes()
        assert data[:8] == PNG_SIGNATURE, f
    assert sorted(p.name for p in out.glob("*.png")) == sorted(expected)


def test_cli_reproduce(tmp_path, capsys):
    out = tmp_path / "rep"
    assert cli.main(["reproduce", "--out", str(out), "--engine", "sampled"]) == 0
    printed = capsys.readouterr().out.strip()
    assert printed == str(out / "report.html")
    assert (out / "report.html").is_file()


def test_cli_reproduce_rejects_a_file_as_out(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert cli.main(["reproduce", "--out", str(f), "--engine", "sampled"]) == 2
    assert "--out" in capsys.readouterr().err
