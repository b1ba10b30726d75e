"""The paper page's HTML (``report.html`` of ``ebvs reproduce``): one function per section and
:func:`page` around them.

The runner (:mod:`ebvs_hybrid.report.reproduce`) runs the simulations and writes the files;
the figures come rendered (:class:`~ebvs_hybrid.report.paper_figures.Shot`), the tables from
:mod:`ebvs_hybrid.report.paper_tables`. Nothing here runs a simulation or writes a file.

Example
-------
>>> page("sampled", [], ["<section>…</section>"]).startswith("<!DOCTYPE html>")
True
"""

from __future__ import annotations

from ebvs_hybrid.report.html import escape, figure_html, html_table, num
from ebvs_hybrid.report.paper_figures import Experiment, Shot
from ebvs_hybrid.report.paper_tables import (
    comparison_table,
    moving_table,
    results_table,
    robustness_tables,
    sweep_table,
)
from ebvs_hybrid.version import __version__

__all__ = [
    "DEVIATIONS",
    "DATA_LOAD_NOTE",
    "experiment_section",
    "comparison_section",
    "sweep_section",
    "trigger_section",
    "robustness_section",
    "moving_section",
    "falsification_section",
    "page",
]

DEVIATIONS = (
    "The seed gives neither the target geometry nor the initial poses, so the project deviates "
    "from it in documented ways (docs/design.md). (1) The target is defined so that the desired "
    "features s* are exactly reachable: s* is back-projected at the desired depth Z* from the camera "
    "at the desired joints q*. (2) The initial joint configurations were chosen by "
    "<code>analysis/design_initial_poses.py</code> (seeded camera displacements from the desired pose, "
    "inverse kinematics), kept only when the seed's story holds on the certified continuous engine and "
    "at 25 and 100 frames/s alike: in §5.1 with hold, E1 a feature leaves the band, two bounces off the "
    "band (E2–E5) and E6 a feature enters its square, 6 events and 3 OFF intervals; in §5.2 with "
    "prediction, two events and one OFF interval. (3) The prediction's path parameter is resolved so "
    "that α(τ=0) gives the start pose (the last real image) and the path tends to the desired pose as "
    "τ → ∞ (eq. 7–8 read literally put the end pose at α = 0, contradicting eq. 9). (4) hold keeps the "
    "flange's twist in the robot base frame (the seed's Fig. 8–9 show the end-effector velocity constant "
    "while blind), so the blind pieces of the 3D path are straight."
)

DATA_LOAD_NOTE = (
    "Data load (<code>ebvs_hybrid.analysis.dataload</code>): a grayscale frame camera sends W×H×1 byte per frame; "
    "classical IBVS needs every frame, the event-based strategies only the frames they processed plus one "
    "8-byte message per region crossing. An event camera (DVS) sends one 8-byte event (x, y, timestamp, "
    "polarity) per pixel brightness change: four circular marks of 10 px diameter moving at |ṡ<sub>i</sub>| "
    "px/s give 2·10·|ṡ<sub>i</sub>| events/s each (leading and trailing edges, one contrast level), "
    "integrated over the run (a static, textureless background, no sensor noise). 1 MB = 10<sup>6</sup> bytes."
)

CSS = """
body{font-family:sans-serif;max-width:1320px;margin:2em auto;padding:0 1em;color:#222}
h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em}
table.results{border-collapse:collapse;font-size:.85em;margin:1em 0}
table.results th,table.results td{border:1px solid #bbb;padding:.3em .5em;vertical-align:top;text-align:left}
table.results th{background:#eee}
figure{display:inline-block;margin:.5em;vertical-align:top}figure img{max-width:100%;border:1px solid #ddd}
figcaption{font-size:.85em;color:#555}.note{background:#f7f7f0;border-left:4px solid #cc9;padding:.5em 1em}
.beats{background:#dfd}.loses{background:#fdd}.mixed,.ties{background:#ffd}
"""


def _fig(shots: dict[str, Shot], key: str) -> list[str]:
    shot = shots.get(key)
    return [] if shot is None else [figure_html(shot.png, shot.file, shot.caption)]


def experiment_section(exp: Experiment, sc, results, engine: str, shots: dict[str, Shot]) -> str:
    """One paper experiment: its table, the 3D paths, the visibility margins and, per strategy,
    its figures (keys of :func:`~ebvs_hybrid.report.paper_figures.experiment_figures`)."""
    name, section = exp.scenario, exp.section
    lost = [s for s, r in results.items() if r.outcome == "feature_left_image"]
    body = [f"<h3>3D trajectory (seed Fig. {exp.seed_figs[0]})</h3>", *_fig(shots, "trajectory3d")]
    body += ["<h3>Visibility</h3>", *_fig(shots, "visibility")]
    body.append(f"<p>Runs that lost a feature: {escape(', '.join(lost)) if lost else 'no run'}.</p>")
    for s in results:
        mark = " — the seed's strategy for this experiment" if s == exp.seed_strategy else ""
        body.append(f'<h3 id="{name}-{s}">Strategy {escape(s)}{escape(mark)}</h3>')
        for kind in ("image", "velocity", "fig9", "joint_rates", "hybrid_time"):
            body += _fig(shots, f"{s}_{kind}")
    return (
        f'<section id="{name}">\n<h2>{section} {escape(exp.title)} (<code>{name}</code>)</h2>\n'
        f"<p>{escape(sc.description)}</p>\n"
        f"<p>Engine: <code>{engine}</code>; frame period {sc.frame_period:g} s; λ = {sc.lam:g}; "
        f"band {sc.regions.band:g} px, squares {sc.regions.square:g} px; "
        f"s* = {escape(str(sc.s_star.T.reshape(-1).round(1).tolist()))} px.</p>\n"
        f"{results_table(results)}\n" + "\n".join(body) + "\n</section>"
    )


def comparison_section(paper: dict, engine: str) -> str:
    """All strategies side by side; ``paper``: scenario name → (section, scenario, results)."""
    body = [
        f"<p>Every strategy on both paper scenarios ({engine} engine). The prediction error is the "
        "largest ‖s<sub>ctrl</sub> − s‖<sub>∞</sub> over the samples where the law ran on predicted features "
        "(OFF_PREDICT, OFF_ODOMETRY); — where it never did.</p>",
        f'<p class="note">{DATA_LOAD_NOTE}</p>',
    ]
    for name, (section, sc, results) in paper.items():
        body += [f'<h3 id="comparison-{name}">{section} (<code>{name}</code>)</h3>', comparison_table(results, sc)]
    return '<section id="comparison">\n<h2>All strategies side by side</h2>\n' + "\n".join(body) + "\n</section>"


def sweep_section(rows_by_scenario: dict, runs: int, seed: int, strategies, invalid: str) -> str:
    """The small sweep: per scenario, its rows summarised per strategy."""
    body = [
        f"<p>{runs} perturbed starts per scenario (joint perturbation N(0, σ²) with the "
        f"scenario's σ, seed {seed}; <code>ebvs_hybrid.analysis.sweep</code>) × "
        + ", ".join(escape(s) for s in strategies)
        + " on the sampled engine (the trigger rules at the same image budget: their own section above). A draw the scenario rejects (a joint beyond its limits, a feature outside "
        "the image, a point behind the camera) is redrawn, at most 20 draws per start; a start still "
        "invalid is counted apart and left out of the rates. Rows in "
        + ", ".join(f"<code>sweep_{escape(n)}.csv</code>" for n in rows_by_scenario)
        + ".</p>"
    ]
    for name, rows in rows_by_scenario.items():
        body += [
            f'<h3 id="sweep-{escape(name)}"><code>{escape(name)}</code></h3>',
            sweep_table(rows, strategies, invalid),
        ]
    return '<section id="sweep">\n<h2>A small sweep</h2>\n' + "\n".join(body) + "\n</section>"


def trigger_section(compared: dict, n: int, seed: int) -> str:
    """The trigger rules against periodic IBVS at the same image budget (``ebvs compare``'s
    rows, :mod:`ebvs_hybrid.analysis.compare`); ``compared``: scenario name → (section, rows,
    the Pareto figure as a :class:`~ebvs_hybrid.report.paper_figures.Shot`, the rows' CSV file)."""
    from ebvs_hybrid.report.compare_page import COLUMNS_NOTE, VERDICT_NOTE, configurations_table, verdict_table

    files = ", ".join(f"<code>{escape(file)}</code>" for _, _, _, file in compared.values())
    body = [
        f"<p><b>{n} perturbed {'start' if n == 1 else 'starts'} per scenario, seed {seed}</b> (the sweep's "
        "joint perturbation, a rejected start left out), sampled engine: the paper's region rules, the "
        "literature's trigger rules (threshold, self-triggered) at a few σ, <code>ibvs</code> and periodic IBVS "
        "at m = 2, 3, ... until it processes fewer images than every event-based strategy. "
        f"{VERDICT_NOTE} The same rows as <code>ebvs compare SCENARIO --n {n} --seed {seed} --delays ''</code> "
        f"(no delay sweep here: <code>ebvs compare</code> runs it, with more starts). Rows in {files}.</p>"
    ]
    for name, (section, rows, shot, _) in compared.items():
        body += [
            f'<h3 id="triggers-{escape(name)}">{escape(section)} (<code>{escape(name)}</code>)</h3>',
            figure_html(shot.png, shot.file, shot.caption),
            verdict_table(rows, "results verdicts"),
            f"<p>{COLUMNS_NOTE}</p>",
            configurations_table(rows, "results configurations"),
        ]
    return (
        '<section id="triggers">\n<h2>Trigger rules at the same image budget</h2>\n' + "\n".join(body) + "\n</section>"
    )


def robustness_section(rows, scenario: str, file: str, runs: int, noise_levels, focal_errors, strategies) -> str:
    """The robustness grid pixel noise × focal-length error on one scenario."""
    body = [
        f"<p><code>{escape(scenario)}</code> on the sampled engine under pixel noise "
        "σ ∈ {" + ", ".join(f"{x:g}" for x in noise_levels) + "} px (Gaussian, i.i.d. per feature and "
        "frame, on the features the controller extracts; the event generator watches the true image) × "
        "focal-length error δ ∈ {" + ", ".join(f"{100 * x:+.0f} %" for x in focal_errors) + "} (the "
        "controller's f<sub>x</sub>, f<sub>y</sub> are (1 + δ) times the true ones, in L̂, VVS and the "
        f"prediction), {runs} {'start' if runs == 1 else 'starts'} each (the scenario's own start, then perturbed starts "
        "at half the scenario's σ; noise seed = start index). Converged means the <em>true</em> "
        f"features within the tolerance. Rows in <code>{escape(file)}</code>.</p>",
        robustness_tables(
            rows, strategies, tuple(float(x) for x in noise_levels), tuple(float(x) for x in focal_errors)
        ),
    ]
    return (
        '<section id="robustness">\n<h2>Robustness: pixel noise and focal-length error</h2>\n'
        + "\n".join(body)
        + "\n</section>"
    )


def _bounces(n: int) -> str:
    times = {1: "once", 2: "twice"}.get(int(n), f"{int(n)} times")
    return "does not bounce off the wall" if int(n) == 0 else f"bounces {times} off the wall"


def _plate(sc) -> str:
    summ = sc.target_motion.summary() if sc.target_motion is not None else None
    if summ is None:
        return "<p>No target motion in this scenario.</p>"
    return (
        f"<p>The plate is pushed at t = {summ['push_time_s']:g} s at {summ['push_speed_mps']:g} m/s "
        f"(pymunk, Coulomb friction μ = {sc.target_motion.spec.friction:g}), {_bounces(summ['bounces'])}, "
        f"stops at t = {num(summ['stop_time_s'], '{:.3f}')} s, "
        f"{100 * summ['displacement_m']:.1f} cm from where it was "
        f"(≈ {sc.camera.fx * summ['displacement_m'] / sc.Z_star:.0f} px at the desired depth).</p>"
    )


def moving_section(sc, results, engine: str, shots: list[Shot]) -> str:
    """The moving target: the plate's story, the runs' table and the figures."""
    body = [
        f"<p>{escape(sc.description)}</p>",
        _plate(sc),
        moving_table(results),
        "<p>With the frame camera the event generator only reports region crossings, so a strategy that "
        "predicts a static target and stops with every feature in OFF is never woken up; an event camera "
        'sees the plate move and wakes it (the section <a href="#event-camera">An event camera in the '
        "loop</a>).</p>",
        *(figure_html(s.png, s.file, s.caption) for s in shots),
    ]
    return (
        f'<section id="moving-target">\n<h2>Beyond the paper: a moving target (<code>{escape(sc.name)}</code>, '
        f"{engine} engine)</h2>\n" + "\n".join(body) + "\n</section>"
    )


FALSIFY_HEAD = (
    "strategy",
    "least robustness found",
    "start: q0 + Δq, Δq [deg]",
    "run from it (sampled)",
    "events",
    "min border margin [px]",
    "scenario file",
)


def falsification_section(rows, scenario: str, spec: str, budget: int, seed: int) -> str:
    """The least robust start per strategy (rows of
    :func:`~ebvs_hybrid.report.reproduce.falsified_rows`), with the search's budget."""
    body = []
    for row in rows:
        f = row["falsification"]
        if f is None:
            cells = (escape(row["strategy"]), f"no valid start among the {budget} runs", "—", "—", "—", "—", "—")
            body.append((f"strategy-{row['strategy']}", cells))
            continue
        verdict = "satisfied" if f.robustness >= 0 else "<b>violated</b>"
        cells = (
            escape(row["strategy"]),
            f"ρ = {f.robustness:.4g} ({verdict})",
            "[" + ", ".join(f"{x:+.2f}" for x in row["dq_deg"]) + "]",
            escape(row["outcome"]),
            str(row["n_events"]),
            num(row["min_border_margin_px"], "{:.1f}"),
            f"<code>{escape(row['file'])}</code>",
        )
        body.append((f"strategy-{row['strategy']}", cells))
    f0 = next((r["falsification"] for r in rows if r["falsification"] is not None), None)
    formula = f"<code>{escape(f0.spec.formula)}</code>" if f0 is not None else ""
    intro = (
        f"<p>For each strategy, the start of <code>{escape(scenario)}</code> that is least robust for the "
        f"spec <code>{escape(spec)}</code> ({formula}; ρ in px, ρ &lt; 0: a feature left the image), "
        f"searched by CMA-ES (<code>ebvs_hybrid.analysis.falsify</code>, seed {seed}) in the box of ±3 σ per "
        f"joint around the scenario's start, on the sampled engine's batch path. <b>Budget: {budget} runs per "
        "strategy</b>, kept small so that the report stays quick: a larger budget (<code>ebvs falsify … "
        "--budget 300</code>) can find a less robust start, and a positive ρ here is no proof that none "
        "violates the spec. Each worst start is written as a scenario file that reproduces its robustness "
        "(<code>ebvs check FILE --strategy S --engine sampled</code>).</p>"
    )
    return (
        f'<section id="falsification">\n<h2>Falsification: the least robust start per strategy</h2>\n{intro}\n'
        + html_table(FALSIFY_HEAD, body, "results falsification")
        + "\n</section>"
    )


def page(engine: str, strategies, sections) -> str:
    """The whole page around the sections."""
    from ebvs_hybrid.hybrid.strategies import plugin

    names = ", ".join(f"<b>{escape(s)}</b> ({escape(plugin(s).help or plugin(s).label)})" for s in strategies)
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>EBVS reproduction of the seed's §5 ({engine} engine)</title><style>{CSS}</style></head><body>\n"
        f"<h1>Event-based visual servoing with features' prediction: reproduction of §5 (Fig. 6–11)</h1>\n"
        f"<p>Both paper experiments, each run with every strategy: {names}. Engine: "
        f"<code>{engine}</code>, ebvs_hybrid {__version__}. Events are the crossings that "
        f'flip "some feature is in an ON region" (E1…En as in the seed). After the experiments: all '
        f"strategies side by side with their data load, the trigger rules against periodic IBVS at the same "
        f"image budget, a small sweep, robustness to pixel noise and "
        f"focal-length error, basin maps of both scenarios, a moving target and the least robust start per strategy.</p>\n"
        f'<p class="note"><b>Deviations from the seed.</b> {DEVIATIONS}</p>\n'
        + "\n".join(sections)
        + "\n</body></html>\n"
    )
