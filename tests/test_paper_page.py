"""ebvs_hybrid.report.paper_page: sections built from given data (no run)."""

import re
from types import SimpleNamespace

import numpy as np

from ebvs_hybrid.report.paper_page import falsification_section, page
from ebvs_hybrid.scenario.spec_grammar import Spec


def _row(strategy, rho):
    f = SimpleNamespace(robustness=rho, spec=Spec("visible", "always (margin >= 0)"))
    return dict(
        strategy=strategy,
        falsification=f,
        dq_deg=np.arange(7) - 3.0,
        outcome="converged" if rho >= 0 else "feature_left_image",
        n_events=2,
        min_border_margin_px=rho,
        file=f"falsified_paper-5.1_{strategy}.toml",
    )


def test_falsification_section_states_the_budget_and_each_verdict():
    rows = [_row("ibvs", 0.25), _row("hold", -310.7), dict(strategy="predict", falsification=None, file=None)]
    sec = falsification_section(rows, "paper-5.1", "visible", 40, 1)
    assert "Budget: 40 runs per strategy" in sec and "seed 1" in sec and "always (margin &gt;= 0)" in sec
    cells = {k: re.findall(r"<td>(.*?)</td>", v) for k, v in re.findall(r'<tr class="strategy-(\w+)">(.*?)</tr>', sec)}
    assert cells["ibvs"][1] == "ρ = 0.25 (satisfied)" and cells["hold"][1] == "ρ = -310.7 (<b>violated</b>)"
    assert cells["hold"][2] == "[-3.00, -2.00, -1.00, +0.00, +1.00, +2.00, +3.00]"
    assert cells["predict"][1] == "no valid start among the 40 runs"


def test_page_wraps_the_sections():
    text = page("sampled", ["hold"], ['<section id="x">X</section>'])
    assert text.startswith("<!DOCTYPE html>") and '<section id="x">X</section>' in text
    assert "<b>hold</b> (the last command held while blind)" in text and "Deviations from the seed" in text
