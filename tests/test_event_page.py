"""ebvs_hybrid.report.event_page: the report's event-camera section (its full run is in test_reproduce)."""

import re

import matplotlib

matplotlib.use("Agg")

from ebvs_hybrid.analysis.event_load import event_load_row
from ebvs_hybrid.report.event_page import LOAD_HEAD, event_camera_section


def test_the_load_table_shows_the_rows_of_event_load_and_nothing_half_written(tmp_path):
    written = {}
    html = event_camera_section(
        tmp_path, "paper-5.2", ["ibvs"], "ibvs", None, (), write=lambda p, b: written.__setitem__(p.name, b)
    )
    assert "event-wake" not in html  # no moving-target part asked for
    assert sorted(written) == ["events_paper-5.2_ibvs_accumulated.png", "events_paper-5.2_ibvs_rate.png"]
    assert not list(tmp_path.iterdir())  # every file through the given writer
    row = event_load_row("paper-5.2", "ibvs")
    cells = re.findall(r"<td>(.*?)</td>", re.search(r'<tr class="strategy-ibvs">(.*?)</tr>', html, re.S).group(1))
    assert len(cells) == len(LOAD_HEAD)
    assert cells[5] == str(row["event_camera_events"]) and cells[4] == f"{row['event_camera_bytes'] / 1e6:.3f}"
