"""The strategy plug-ins: a toy strategy registered from outside the package that the
engines, the CLI, a sweep and the report then accept (docs/extending.md); the registry itself
is tested in test_registry.py."""

import json
from dataclasses import dataclass

import numpy as np
import pytest

import ebvs_hybrid
from ebvs_hybrid.cli.main import main
from ebvs_hybrid.hybrid.modes import Mode, Strategy
from ebvs_hybrid.hybrid.strategies import REGISTRY, StrategyPlugin, register


@dataclass(frozen=True)
class Creep(StrategyPlugin):
    """The docs' example: half of the last command held while blind."""

    def enter(self, aut, d, t, resumed):
        v = d.v_last if resumed else 0.5 * d.v_last
        return d.replace(mode=self.off_mode, t_entry=t, v_last=v)


CREEP = Creep(
    "creep", Mode.OFF_HOLD, "EBVS, half the last velocity", "tab:olive", "--", help="half of the last command held"
)


@pytest.fixture
def creep():
    register(CREEP)
    yield CREEP
    REGISTRY.pop("creep")
    Strategy._members.pop("creep")
    delattr(Strategy, "CREEP")


def test_a_registered_strategy_runs_and_holds_half_the_command(creep, paper51):
    sc = paper51.replace(hold_frame="camera")
    r = ebvs_hybrid.simulate(sc, strategy="creep", engine="sampled")
    h = ebvs_hybrid.simulate(sc, strategy="hold", engine="sampled")
    assert r.strategy == "creep" and r.outcome == "converged"
    k = int(np.argmax(r.mode == "OFF_HOLD"))  # the first blind sample: the halved last command
    np.testing.assert_allclose(r.twist[k], 0.5 * h.twist[k - 1], rtol=1e-9, atol=1e-12)
    assert r.metrics["time_in_mode"]["OFF_HOLD"] > 0


def test_a_registered_strategy_goes_through_the_cli_a_sweep_and_the_report(creep, capsys, tmp_path):
    assert main(["simulate", "paper-5.1", "--strategy", "creep", "--engine", "sampled", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["strategy"] == "creep"
    out = tmp_path / "s.csv"
    assert (
        main(
            [
                "sweep",
                "paper-5.1",
                "--n",
                "3",
                "--seed",
                "1",
                "--strategies",
                "creep,hold",
                "--workers",
                "1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    text = out.read_text()
    assert text.count("\n0,creep,") + text.count("\n1,creep,") + text.count("\n2,creep,") == 3
    capsys.readouterr()
    page = tmp_path / "r.html"
    assert main(["report", str(out), "--out", str(page)]) == 0
    assert "creep" in page.read_text()


def test_help_lists_every_registered_strategy(creep, capsys):
    assert main(["simulate", "--help"]) == 0
    assert "creep: half of the last command held" in " ".join(capsys.readouterr().out.split())
