"""The built-in paper scenarios behave as the seed's §5.1 and §5.2, on both engines."""

import pytest

ENGINES = ["continuous", "sampled"]


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("name", ["paper-5.1", "paper-5.2"])
@pytest.mark.parametrize("strategy", ["ibvs", "hold", "predict"])
def test_every_run_converges_below_half_a_pixel(paper_runs, name, strategy, engine):
    m = paper_runs[(name, strategy, engine)].metrics
    assert m["outcome"] == "converged" and m["final_error_px"] <= 0.5 + 1e-9


SEED_5_1 = [("band", "out"), ("band", "in"), ("band", "out"), ("band", "in"), ("band", "out"), ("square", "in")]


def _story(m):
    return [(e["region"], e["direction"]) for e in m["events"]]


def _features(m):
    return [e["feature"] for e in m["events"]]


@pytest.mark.parametrize("engine", ENGINES)
def test_5_1_hold_tells_the_seeds_story(paper_runs, engine):
    """Seed §5.1: E1 a feature leaves the band, features bounce off the band twice (in and
    out), E6 a feature enters its square: 6 events, 3 OFF intervals, converged."""
    m = paper_runs[("paper-5.1", "hold", engine)].metrics
    assert _story(m) == SEED_5_1 and m["off_intervals"] == 3 and m["converged"]


def test_5_1_hold_story_at_100_frames_and_with_a_1_ms_step(paper51, paper_runs):
    """The same event sequence (features too) at 100 frames/s and on the continuous engine
    with a 1 ms step bound: the story is not an artefact of one frame rate or step."""
    import ebvs_hybrid

    ref = paper_runs[("paper-5.1", "hold", "continuous")].metrics
    fast = ebvs_hybrid.simulate(paper51.with_frame_period(0.01), strategy="hold", engine="sampled").metrics
    fine = ebvs_hybrid.simulate(paper51.replace(max_step=1e-3), strategy="hold", engine="continuous").metrics
    for m in (fast, fine, paper_runs[("paper-5.1", "hold", "sampled")].metrics):
        assert _story(m) == SEED_5_1 and _features(m) == _features(ref) and m["off_intervals"] == 3
    assert [e["t"] for e in fine["events"]] == pytest.approx([e["t"] for e in ref["events"]], abs=1e-6)


def test_5_1_hold_3d_path_changes_direction_three_times(paper51, paper_runs):
    """Seed Fig. 6: the flange path is straight in each OFF span (the base-frame hold) and
    turns three times: between the three blind pieces and into the final approach."""
    import numpy as np

    from ebvs_hybrid.hybrid.metrics import off_spans
    from ebvs_hybrid.model.geometry import chord_distance

    r = paper_runs[("paper-5.1", "hold", "continuous")]
    p = np.array([paper51.robot.fkine(q)[:3, 3] for q in r.q])
    pieces = [np.flatnonzero((r.t >= t0) & (r.t <= t1)) for t0, t1, _ in off_spans(r.t, r.mode)]
    assert all(chord_distance(p[k], p[k[0]], p[k[-1]]) < 1e-6 for k in pieces)  # straight blind pieces
    pieces.append(np.flatnonzero(r.t >= r.t[pieces[-1][-1]]))
    dirs = [(p[k[-1]] - p[k[0]]) / np.linalg.norm(p[k[-1]] - p[k[0]]) for k in pieces]
    angles = [np.degrees(np.arccos(np.clip(a @ b, -1, 1))) for a, b in zip(dirs, dirs[1:])]
    assert len(angles) == 3 and min(angles) > 20.0


@pytest.mark.parametrize("engine", ENGINES)
def test_5_2_predict_one_off_interval_two_events(paper_runs, engine):
    m = paper_runs[("paper-5.2", "predict", engine)].metrics
    assert m["off_intervals"] == 1 and m["n_events"] == 2
    e1, e2 = m["events"]
    assert (e1["region"], e1["direction"]) == ("band", "out")
    assert (e2["region"], e2["direction"]) == ("square", "in")


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("name", ["paper-5.1", "paper-5.2"])
def test_classical_ibvs_processes_more_images_than_predict(paper_runs, name, engine):
    ibvs = paper_runs[(name, "ibvs", engine)].metrics
    pred = paper_runs[(name, "predict", engine)].metrics
    assert ibvs["images_processed"] > pred["images_processed"]
    assert ibvs["mode_switches"] == 0 and ibvs["n_events"] >= 1  # events counted, never acted on


def test_the_results_table_is_what_the_code_prints(paper_runs):
    import importlib.util
    from pathlib import Path

    root = Path(__file__).parents[1]
    spec = importlib.util.spec_from_file_location("paper_table", root / "analysis" / "paper_table.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    results = (root / "docs" / "results.md").read_text()
    block = results.split("<!-- paper-table: analysis/paper_table.py -->\n")[1].split("\n<!-- /paper-table -->")[0]
    assert block == mod.paper_table(paper_runs)
    block = results.split("<!-- limits-table: analysis/paper_table.py --limits -->\n")[1].split(
        "\n<!-- /limits-table -->"
    )[0]
    assert block == mod.limits_table(paper_runs)


@pytest.mark.parametrize("path, virtual, real", [("seed", 8.1, 13.3), ("camera-line", 0.0, 11.5)])
def test_5_2_blind_path_deviations_as_docs_model_states_them(paper52, path, virtual, real):
    import ebvs_hybrid

    d = ebvs_hybrid.simulate(paper52.replace(prediction_path=path), strategy="predict", engine="continuous").diagnostics
    assert d["predicted_path_deviation_mm"] == pytest.approx(virtual, abs=0.05)
    assert d["max_chord_deviation_mm"] == pytest.approx(real, abs=0.05)


NUMBERS = {"one": 1, "two": 2, "three": 3, "four": 4, "five": 5, "six": 6, "seven": 7, "eight": 8}


def _stated(text: str) -> dict:
    """The counts a text states: ``n events`` / ``n OFF interval(s)`` (digits or words) and
    the highest event label ``E<k>`` (E1…E6 implies 6 events)."""
    import re

    def count(pattern):
        found = {NUMBERS.get(w.lower()) if not w.isdigit() else int(w) for w in re.findall(pattern, text)}
        found.discard(None)
        assert len(found) <= 1, (pattern, text)
        return found.pop() if found else None

    labels = [int(k) for k in re.findall(r"\bE(\d+)\b", text)]
    return {
        "events": count(r"\b(\w+) events?\b"),
        "labels": max(labels) if labels else None,
        "off": count(r"\b(\w+) OFF intervals?\b"),
    }


@pytest.mark.parametrize("engine", ENGINES)
def test_the_texts_state_the_runs_counts(paper_runs, engine):
    """Issue 13.4: the scenario descriptions and the report's deviations box say how many
    events and OFF intervals the seed's strategy gives; those numbers are the runs' own."""
    from ebvs_hybrid.report.paper_page import DEVIATIONS
    from ebvs_hybrid.scenario.definition import load_scenario

    box_51, box_52 = DEVIATIONS.split("in §5.2", 1)
    box_51 = box_51.split("in §5.1", 1)[1]
    checked = 0
    for name, strategy, box in (("paper-5.1", "hold", box_51), ("paper-5.2", "predict", box_52)):
        m = paper_runs[(name, strategy, engine)].metrics
        for text in (load_scenario(name).description, box):
            said = _stated(text)
            for key, value in (("events", m["n_events"]), ("labels", m["n_events"]), ("off", m["off_intervals"])):
                if said[key] is not None:
                    assert said[key] == value, (name, key, text)
                    checked += 1
    assert checked >= 6  # each text states something, or the test checks nothing
