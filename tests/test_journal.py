"""ebvs_hybrid.analysis.journal: the user's rows are never lost or mixed (issue 12).

A journal records the fingerprint of what defines its rows and ``--resume`` refuses any
other sweep's; outputs are never followed through a symbolic link; a finished file is
replaced only by a complete one; one sweep per output."""

from __future__ import annotations

import json
import os

import pytest

from ebvs_hybrid.analysis.journal import OutputLock, fingerprint, journal_path, lock_path, meta_path
from ebvs_hybrid.analysis.sweep import LocalExecutor, read_results, sweep
from ebvs_hybrid.cli import main as cli
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.scenario.definition import load_scenario, scenario_to_toml

STRATEGIES = ["hold", "ibvs"]


class StopAfter:
    """An in-process executor interrupted (as by Ctrl-C) after ``k`` chunks (one run of every
    strategy each, in these small sweeps) reached the journal."""

    def __init__(self, k):
        self.k = k

    def imap_unordered(self, fn, tasks, **kw):
        for i, row in enumerate(LocalExecutor(1).imap_unordered(fn, tasks, **kw)):
            if i == self.k:
                raise KeyboardInterrupt
            yield row


def interrupted(scenario, out, k=2, n=3, seed=1):
    with pytest.raises(KeyboardInterrupt):
        sweep(scenario, n, seed, STRATEGIES, out, StopAfter(k), progress=False)
    assert len(read_results(journal_path(out))) == k * len(STRATEGIES)


def one_error_line(argv, capsys) -> str:
    rc = cli.main(argv)
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("ebvs: error: ") and len(err.splitlines()) == 1, err
    return err


def test_resume_refuses_another_scenarios_journal(tmp_path, capsys):
    out = tmp_path / "s.csv"
    interrupted("paper-5.1", out)
    before = journal_path(out).read_bytes()
    argv = ["sweep", "paper-5.2", "--n", "3", "--seed", "1", "--strategies", "hold,ibvs", "--workers", "1"]
    err = one_error_line([*argv, "--out", str(out), "--resume"], capsys)
    assert "its scenario is 'paper-5.1 sha256:" in err and "paper-5.2 sha256:" in err
    assert journal_path(out).read_bytes() == before and not out.exists()


@pytest.mark.parametrize(
    "change, entry", [(dict(seed=2), "seed"), (dict(n=4), "n"), (dict(engine="continuous"), "engine")]
)
def test_resume_names_the_first_entry_that_differs(tmp_path, change, entry):
    out = tmp_path / "s.csv"
    interrupted("paper-5.2", out)
    kw = dict(n=3, seed=1, engine="sampled") | change
    with pytest.raises(ModelError, match=f"its {entry} is"):
        sweep(
            "paper-5.2",
            kw["n"],
            kw["seed"],
            STRATEGIES,
            out,
            LocalExecutor(1),
            progress=False,
            engine=kw["engine"],
            resume=True,
        )


def test_a_scenario_file_edited_between_kill_and_resume_is_refused(tmp_path):
    toml = tmp_path / "mine.toml"
    toml.write_text(scenario_to_toml(load_scenario("paper-5.2")))
    out = tmp_path / "s.csv"
    interrupted(str(toml), out)
    toml.write_text(toml.read_text().replace("\nlambda = 0.1\n", "\nlambda = 0.15\n", 1))
    assert load_scenario(str(toml)).lam == 0.15
    with pytest.raises(ModelError, match="its scenario is"):
        sweep(str(toml), 3, 1, STRATEGIES, out, LocalExecutor(1), progress=False, resume=True)


def test_an_edited_journal_is_refused_in_one_line(tmp_path, capsys):
    out = tmp_path / "s.csv"
    interrupted("paper-5.2", out)
    j = journal_path(out)
    lines = j.read_text().splitlines(keepends=True)
    argv = ["sweep", "paper-5.2", "--n", "3", "--seed", "1", "--strategies", "hold,ibvs", "--workers", "1"]
    argv += ["--out", str(out), "--resume"]
    j.write_text("".join(lines[1:]))  # the fingerprint line removed
    assert "fingerprint line" in one_error_line(argv, capsys)
    fp = json.loads(lines[0][len("# ebvs sweep ") :]) | {"version": "0.0.1"}
    j.write_text("# ebvs sweep " + json.dumps(fp) + "\n" + "".join(lines[1:]))
    assert "its version is '0.0.1'" in one_error_line(argv, capsys)
    j.write_bytes(lines[0].encode() + b"\xff\xfe not utf-8\n")
    one_error_line(argv, capsys)


def test_a_rerun_keeps_the_finished_file_until_the_new_one_is_complete(tmp_path):
    out = tmp_path / "s.csv"
    rows = sweep("paper-5.2", 3, 1, STRATEGIES, out, LocalExecutor(1), progress=False)
    finished = out.read_bytes()
    with pytest.raises(KeyboardInterrupt):  # Ctrl-C early in a rerun without --resume
        sweep("paper-5.2", 3, 2, STRATEGIES, out, StopAfter(1), progress=False)
    assert out.read_bytes() == finished and len(rows) == 6
    assert json.loads(meta_path(out).read_text())["seed"] == 1  # the fingerprint still describes the file
    # the unfinished rerun is not silently dropped: a fresh sweep is refused, resuming it works
    with pytest.raises(ModelError, match="unfinished sweep"):
        sweep("paper-5.2", 3, 2, STRATEGIES, out, LocalExecutor(1), progress=False)
    sweep("paper-5.2", 3, 2, STRATEGIES, out, LocalExecutor(1), progress=False, resume=True)
    assert out.read_bytes() != finished and json.loads(meta_path(out).read_text())["seed"] == 2


def test_resume_of_a_finished_file_checks_its_fingerprint(tmp_path):
    out = tmp_path / "s.csv"
    sweep("paper-5.1", 3, 1, STRATEGIES, out, LocalExecutor(1), progress=False)
    before = out.read_bytes()
    with pytest.raises(ModelError, match="its scenario is 'paper-5.1"):
        sweep("paper-5.2", 3, 1, STRATEGIES, out, LocalExecutor(1), progress=False, resume=True)
    meta_path(out).unlink()  # a file without its fingerprint: not resumable, never mixed
    with pytest.raises(ModelError, match="fingerprint"):
        sweep("paper-5.1", 3, 1, STRATEGIES, out, LocalExecutor(1), progress=False, resume=True)
    assert out.read_bytes() == before


def test_a_symlinked_out_is_refused_and_its_target_untouched(tmp_path, capsys):
    target = tmp_path / "precious.csv"
    target.write_text("keep me\n")
    link = tmp_path / "s.csv"
    link.symlink_to(target)
    one_error_line(["sweep", "paper-5.2", "--n", "2", "--workers", "1", "--out", str(link)], capsys)
    assert target.read_text() == "keep me\n"
    out = tmp_path / "t.csv"  # a symbolic link where the journal goes is not followed either
    journal_path(out).symlink_to(target)
    with pytest.raises(ModelError, match="symbolic link"):
        sweep("paper-5.2", 2, 1, STRATEGIES, out, LocalExecutor(1), progress=False, resume=True)
    assert target.read_text() == "keep me\n"


def test_one_sweep_per_output(tmp_path, capsys):
    out = tmp_path / "s.csv"
    with OutputLock(out):  # as a running sweep holds it
        assert lock_path(out).read_text().strip() == str(os.getpid())
        err = one_error_line(["sweep", "paper-5.2", "--n", "2", "--workers", "1", "--out", str(out)], capsys)
        assert "no other sweep is writing" in err and f"pid {os.getpid()}" in err
    assert not lock_path(out).exists() and not out.exists()
    sweep("paper-5.2", 2, 1, STRATEGIES, out, LocalExecutor(1), progress=False)  # free again
    assert not lock_path(out).exists()


def test_the_fingerprint_holds_what_defines_the_rows():
    sc = load_scenario("paper-5.2")
    fp = fingerprint(
        sc, engine="sampled", backend="auto", seed=2**60 + 1, n=5, scale=0.5, strategies=["hold"], specs=False
    )
    assert fp["seed"] == 2**60 + 1 and fp["scale"] == "0.5" and fp["strategies"] == ["hold"]
    other = fingerprint(
        sc.replace(lam=sc.lam * 2),
        engine="sampled",
        backend="auto",
        seed=1,
        n=5,
        scale=0.5,
        strategies=["hold"],
        specs=False,
    )
    assert other["scenario"] != fp["scenario"] and other["scenario"].startswith("paper-5.2 sha256:")
