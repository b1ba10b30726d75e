"""Reproduce the seed's §5 (Fig. 6–11) as PNG figures and one self-contained HTML page.

:func:`reproduce` runs both paper scenarios (``paper-5.1``, ``paper-5.2``) with every
strategy of :class:`~ebvs_hybrid.hybrid.automaton.Strategy` on one engine, saves every figure of
:mod:`ebvs_hybrid.report.figures` as PNG and writes ``report.html`` with the PNGs embedded as
``data:image/png;base64`` URIs (no external assets) and a results table per experiment.
Every file is written atomically (temporary file in the same directory, then ``os.replace``).

Beyond the paper, the report has four more sections:

- ``comparison``: all strategies side by side on both paper scenarios (outcome, events, OFF
  intervals, images processed, time to converge, final error, smallest border margin,
  prediction error, and the data load of a frame camera against an event camera,
  :mod:`ebvs_hybrid.analysis.dataload`);
- ``sweep``: a small Monte Carlo sweep (:func:`ebvs_hybrid.analysis.sweep.sweep`, ``sweep_runs``
  perturbed starts × all strategies, sampled engine) per paper scenario, summarised per
  strategy; the rows are written to ``sweep_<scenario>.csv``;
- ``robustness``: pixel noise × focal-length error (:mod:`ebvs_hybrid.servo.uncertainty`) on
  ``paper-5.2`` (:func:`robustness_rows`, sampled engine): success rate and final error per
  strategy and condition; rows in ``robustness_<scenario>.csv``;
- ``moving-target``: the scenario whose plate is pushed during OFF_PREDICT
  (:mod:`ebvs_hybrid.model.moving_target`), every strategy with its prediction error.

The sizes (``sweep_runs``, ``robustness_runs``, ``noise_levels``, ``focal_errors``) are
parameters so that tests can run a tiny report.

Example
-------
>>> from ebvs_hybrid.report.reproduce import reproduce
>>> reproduce("out/reproduce", engine="sampled")  # doctest: +SKIP
PosixPath('out/reproduce/report.html')
"""

from __future__ import annotations

import base64
import csv
import dataclasses
import html
import io
import math
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from ebvs_hybrid.analysis.metrics import off_spans
from ebvs_hybrid.engines import Engine
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.files import write_atomic
from ebvs_hybrid.hybrid.automaton import Strategy
from ebvs_hybrid.hybrid.strategies import predicting_modes

__all__ = ["reproduce", "EXPERIMENTS", "robustness_rows", "ROBUSTNESS_COLUMNS"]

#: ``(scenario, section, title, seed figures (3D, image, velocity), the seed's own strategy)``.
EXPERIMENTS = (
    ("paper-5.1", "§5.1", "Experiment without features' prediction", ("6", "7", "8–9"), "hold"),
    (
        "paper-5.2",
        "§5.2",
        "Experiment with features' prediction",
        ("10", "11", "8–9, which the seed shows for §5.1 only"),
        "predict",
    ),
)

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


def _png(fig, dpi=100) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def _fmt(x, spec="{:.3f}"):
    return "—" if x is None else spec.format(x)


def _event_list(result) -> str:
    if not result.events:
        return "none"
    return "<br>".join(
        f"E{n}: t={e.t:.3f} s, feature {e.feature}, {e.region}, {e.direction}"
        for n, e in enumerate(result.events, start=1)
    )


def _off_list(result) -> str:
    spans = off_spans(result.t, result.mode)
    if not spans:
        return "0"
    items = "<br>".join(f"[{a:.3f}, {b:.3f}] s {html.escape(m)}" for a, b, m in spans)
    return f"{len(spans)}<br>{items}"


def _table(results) -> str:
    head = (
        "strategy",
        "outcome",
        "events (n)",
        "events",
        "OFF intervals",
        "images processed / frames",
        "time to converge [s]",
        "final error [px]",
    )
    rows = ["<tr>" + "".join(f"<th>{h}</th>" for h in head) + "</tr>"]
    for strategy, r in results.items():
        m = r.metrics
        cells = (
            html.escape(strategy),
            html.escape(m["outcome"]),
            str(m["n_events"]),
            _event_list(r),
            _off_list(r),
            f"{m['images_processed']} / {m['frames']}",
            _fmt(m["t_final"], "{:.2f}") if m["converged"] else "— (not converged)",
            _fmt(m["final_error_px"]),
        )
        rows.append(
            f'<tr class="strategy-{html.escape(strategy)}">' + "".join(f"<td>{c}</td>" for c in cells) + "</tr>"
        )
    return '<table class="results">\n' + "\n".join(rows) + "\n</table>"


def _img(png: bytes, file: str, caption: str) -> str:
    b64 = base64.b64encode(png).decode("ascii")
    return (
        f'<figure><img id="{html.escape(Path(file).stem)}" alt="{html.escape(caption)}" '
        f'src="data:image/png;base64,{b64}"><figcaption>{html.escape(caption)} '
        f"(<code>{html.escape(file)}</code>)</figcaption></figure>"
    )


_CSS = """
body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em}
table.results{border-collapse:collapse;font-size:.85em;margin:1em 0}
table.results th,table.results td{border:1px solid #bbb;padding:.3em .5em;vertical-align:top;text-align:left}
table.results th{background:#eee}
figure{display:inline-block;margin:.5em;vertical-align:top}figure img{max-width:100%;border:1px solid #ddd}
figcaption{font-size:.85em;color:#555}.note{background:#f7f7f0;border-left:4px solid #cc9;padding:.5em 1em}
"""


# ------------------------------------------------------------------ beyond the paper
MB = 1e6  # bytes


def _num(x, spec="{:.2f}"):
    """A float for a table cell; None or non-finite as a dash."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return spec.format(x)


def _html_table(head, rows, cls="results") -> str:
    """``rows``: ``(row class or "", cells)``; cells are HTML already."""
    out = ["<tr>" + "".join(f"<th>{h}</th>" for h in head) + "</tr>"]
    for klass, cells in rows:
        attr = f' class="{html.escape(klass)}"' if klass else ""
        out.append(f"<tr{attr}>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    return f'<table class="{cls}">\n' + "\n".join(out) + "\n</table>"


def _prediction_error(result):
    """Max over OFF_PREDICT / OFF_ODOMETRY samples of ``‖s_ctrl - s‖∞`` (px); None when the
    law never ran on predicted features."""
    diag = getattr(result, "diagnostics", None)
    if isinstance(diag, dict) and "prediction_error_px" in diag:
        return diag["prediction_error_px"]
    cf = getattr(result, "controller_features", None)
    if cf is None:
        return None
    pred = np.isin(result.mode, predicting_modes())
    diff = np.abs(cf[pred] - result.features[pred])
    return float(np.nanmax(diff)) if pred.any() and np.isfinite(diff).any() else None


COMPARISON_HEAD = (
    "strategy",
    "outcome",
    "events",
    "OFF intervals",
    "images processed / frames",
    "time to converge [s]",
    "final error [px]",
    "min border margin [px]",
    "prediction error [px]",
    "frame camera [MB]",
    "event camera [MB]",
)


def _comparison_table(results, sc) -> str:
    """All strategies side by side on one scenario, with the data load per strategy."""
    from ebvs_hybrid.analysis.dataload import data_load

    rows = []
    for strategy, r in results.items():
        m = r.metrics
        d = data_load(r, sc)
        rows.append(
            (
                f"strategy-{strategy}",
                (
                    html.escape(strategy),
                    html.escape(m["outcome"]),
                    str(m["n_events"]),
                    str(m["off_intervals"]),
                    f"{m['images_processed']} / {m['frames']}",
                    _num(m["t_final"]) if m["converged"] else "—",
                    _num(m["final_error_px"], "{:.3f}"),
                    _num(m["min_border_margin_px"], "{:.1f}"),
                    _num(_prediction_error(r), "{:.1f}"),
                    _num(d["frame_camera_bytes"] / MB),
                    _num(d["event_camera_bytes"] / MB, "{:.3f}"),
                ),
            )
        )
    return _html_table(COMPARISON_HEAD, rows, "results comparison")


DATA_LOAD_NOTE = (
    "Data load (<code>ebvs_hybrid.analysis.dataload</code>): a grayscale frame camera sends W×H×1 byte per frame; "
    "classical IBVS needs every frame, the event-based strategies only the frames they processed plus one "
    "8-byte message per region crossing. An event camera (DVS) sends one 8-byte event (x, y, timestamp, "
    "polarity) per pixel brightness change: four circular marks of 10 px diameter moving at |ṡ<sub>i</sub>| "
    "px/s give 2·10·|ṡ<sub>i</sub>| events/s each (leading and trailing edges, one contrast level), "
    "integrated over the run (a static, textureless background, no sensor noise). 1 MB = 10<sup>6</sup> bytes."
)


def _rate_cell(k: int, n: int) -> str:
    from ebvs_hybrid.report.study import wilson_interval

    if n == 0:
        return "—"
    lo, hi = wilson_interval(k, n)
    return f"{k}/{n} ({100 * k / n:.0f} %, 95 % CI {100 * lo:.0f}–{100 * hi:.0f} %)"


def _median(values):
    a = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    return float(np.median(a)) if a.size else None


def _sweep_table(rows, strategies) -> str:
    from ebvs_hybrid.analysis.sweep import INVALID_START

    head = (
        "strategy",
        "converged (valid starts)",
        "invalid starts",
        "other outcomes",
        "events (mean)",
        "OFF intervals (mean)",
        "images processed (mean)",
        "time to converge, median [s]",
        "final error, median [px]",
        "min border margin, min [px]",
    )
    out = []
    for s in strategies:
        rs = [r for r in rows if r["strategy"] == s]
        valid = [r for r in rs if r["outcome"] != INVALID_START]
        conv = [r for r in valid if r["converged"]]
        others = Counter(r["outcome"] for r in valid if not r["converged"])
        mean = lambda key: _num(float(np.mean([r[key] for r in valid])), "{:.1f}") if valid else "—"
        margins = [r["min_border_margin_px"] for r in valid if math.isfinite(r["min_border_margin_px"])]
        out.append(
            (
                f"strategy-{s}",
                (
                    html.escape(s),
                    _rate_cell(len(conv), len(valid)),
                    str(len(rs) - len(valid)),
                    html.escape(", ".join(f"{o}: {c}" for o, c in sorted(others.items()))) or "none",
                    mean("n_events"),
                    mean("off_intervals"),
                    mean("images_processed"),
                    _num(_median(r["t_converge"] for r in conv)),
                    _num(_median(r["final_error_px"] for r in valid), "{:.3f}"),
                    _num(min(margins) if margins else None, "{:.1f}"),
                ),
            )
        )
    return _html_table(head, out, "results sweep")


ROBUSTNESS_COLUMNS = (
    "scenario",
    "pixel_noise_px",
    "focal_error",
    "run",
    "strategy",
    "outcome",
    "converged",
    "n_events",
    "images_processed",
    "t_converge",
    "final_error_px",
    "prediction_error_px",
)


def robustness_rows(
    scenario="paper-5.2",
    noise_levels=(0.0, 0.5, 1.0, 2.0),
    focal_errors=(-0.1, 0.0, 0.1),
    runs: int = 3,
    strategies=None,
    engine: str = "sampled",
    seed: int = 0,
    scale: float = 0.5,
) -> list[dict]:
    """Runs of ``scenario`` under every pixel noise σ (px) × focal-length error δ (the
    controller's ``fx, fy`` are ``(1 + δ)`` times the true ones) × start × strategy.

    Start 0 is the scenario's own ``q0``; starts ``1 … runs-1`` are perturbed as in a sweep
    (:func:`ebvs_hybrid.analysis.sweep.draw_perturbations` with ``seed`` and ``scale``); the noise of
    start ``i`` is drawn with ``noise_seed = i``. A perturbed start the scenario rejects is
    left out. Returns rows with the keys :data:`ROBUSTNESS_COLUMNS`.
    """
    import ebvs_hybrid
    from ebvs_hybrid.analysis.perturbation import _check_n, draw_perturbations
    from ebvs_hybrid.analysis.sweep import parse_strategies
    from ebvs_hybrid.scenario.definition import load_scenario

    sc = load_scenario(scenario)
    runs = _check_n(runs)
    strategies = parse_strategies([x.value for x in Strategy] if strategies is None else strategies)
    dq = np.vstack([np.zeros((1, sc.q0.size)), draw_perturbations(sc, runs, seed, scale)[1:]])
    starts = []
    for i, d in enumerate(dq):
        try:
            starts.append((i, sc.replace(q0=sc.q0 + np.radians(d))))
        except ModelError:
            continue
    rows = []
    for sigma in noise_levels:
        for delta in focal_errors:
            for i, sc_i in starts:
                unc = dataclasses.replace(
                    sc_i.uncertainty, pixel_noise_px=float(sigma), focal_error=float(delta), noise_seed=i
                )
                sc_run = sc_i.replace(uncertainty=unc)
                for s in strategies:
                    r = ebvs_hybrid.simulate(sc_run, strategy=s, engine=engine)
                    m = r.metrics
                    rows.append(
                        {
                            "scenario": sc.name,
                            "pixel_noise_px": float(sigma),
                            "focal_error": float(delta),
                            "run": i,
                            "strategy": s,
                            "outcome": m["outcome"],
                            "converged": bool(m["converged"]),
                            "n_events": int(m["n_events"]),
                            "images_processed": int(m["images_processed"]),
                            "t_converge": float(m["t_final"]) if m["converged"] else math.nan,
                            "final_error_px": float(m["final_error_px"]),
                            "prediction_error_px": (lambda e: math.nan if e is None else float(e))(
                                _prediction_error(r)
                            ),
                        }
                    )
    return rows


def _rows_csv(rows, columns) -> bytes:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(columns)
    for r in rows:
        w.writerow([repr(r[c]) if isinstance(r[c], float) else r[c] for c in columns])
    return buf.getvalue().encode("utf-8")


def _robustness_tables(rows, strategies, noise_levels, focal_errors) -> str:
    head = ["pixel noise σ [px]", "focal error"] + [
        f"{html.escape(s)}: converged, median final error [px], median time to converge [s]" for s in strategies
    ]
    body = []
    for sigma in noise_levels:
        for delta in focal_errors:
            cells = [f"{sigma:g}", f"{100 * delta:+.0f} %"]
            for s in strategies:
                rs = [
                    r for r in rows if r["strategy"] == s and r["pixel_noise_px"] == sigma and r["focal_error"] == delta
                ]
                k = sum(r["converged"] for r in rs)
                fails = Counter(r["outcome"] for r in rs if not r["converged"])
                note = (
                    ""
                    if not fails
                    else " (" + html.escape(", ".join(f"{o} ×{c}" for o, c in sorted(fails.items()))) + ")"
                )
                t_conv = _median(r["t_converge"] for r in rs if r["converged"])
                cells.append(
                    f"{k}/{len(rs)}{note}, {_num(_median(r['final_error_px'] for r in rs), '{:.3f}')} px, {_num(t_conv)} s"
                )
            body.append((f"condition-{sigma:g}-{delta:g}", cells))
    detail = _html_table(head, body, "results robustness")
    summary = []
    for s in strategies:
        rs = [r for r in rows if r["strategy"] == s]
        k = sum(r["converged"] for r in rs)
        conv = [r for r in rs if r["converged"]]
        summary.append(
            (
                f"strategy-{s}",
                (
                    html.escape(s),
                    _rate_cell(k, len(rs)),
                    _num(_median(r["final_error_px"] for r in rs), "{:.3f}"),
                    _num(max((r["final_error_px"] for r in rs), default=None), "{:.3f}"),
                    _num(_median(r["t_converge"] for r in conv)),
                    _num(_median(r["prediction_error_px"] for r in rs), "{:.1f}"),
                ),
            )
        )
    head2 = (
        "strategy",
        "converged (all conditions)",
        "final error, median [px]",
        "final error, max [px]",
        "time to converge, median [s]",
        "prediction error, median [px]",
    )
    return _html_table(head2, summary, "results robustness-summary") + "\n" + detail


def _motion_figure(results, sc):
    """The pushed plate's displacement over time and the prediction error
    ``‖s_ctrl(t) - s(t)‖∞`` of the strategies that predict."""
    from matplotlib.figure import Figure

    m = sc.target_motion
    fig = Figure(figsize=(12.5, 6.0), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    t_end = max(float(r.t[-1]) for r in results.values())
    t_show = min(t_end, max(2.0, 4 * (m.t_stop or m.t_push)))
    ts = np.linspace(0.0, t_show, 800)
    xyz = np.array([m.planar(t) for t in ts])
    ax1.plot(ts, 100 * xyz[:, 0], label="x (o frame)")
    ax1.plot(ts, 100 * xyz[:, 1], label="y (o frame)")
    for tb in m.bounces():
        ax1.axvline(tb, color="k", ls=":", lw=0.8)
    ax1.axvline(m.t_push, color="tab:red", ls="--", lw=0.8, label="push")
    ax1.set_ylabel("plate displacement [cm]")
    ax1.legend(fontsize=8)
    ax1.set_title(f"{sc.name}: the plate (bounces dotted) and the controller's prediction error", fontsize=10)
    for s, r in results.items():
        cf = getattr(r, "controller_features", None)
        if cf is None:
            continue
        pred = np.isin(r.mode, predicting_modes())
        if not pred.any():
            continue
        d = np.abs(cf - r.features).reshape(len(r.t), -1)
        d = np.where(np.isfinite(d), d, -np.inf).max(axis=1)
        err = np.where(pred & np.isfinite(d), d, np.nan)
        keep = r.t <= t_show
        ax2.plot(r.t[keep], err[keep], label=s)
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("‖s_ctrl − s‖∞ [px]")
    ax2.legend(fontsize=8)
    return fig


MOVING_HEAD = (
    "strategy",
    "outcome",
    "events",
    "OFF intervals",
    "images processed / frames",
    "time to converge [s]",
    "final error [px]",
    "prediction error [px]",
)


def _moving_table(results) -> str:
    rows = []
    for s, r in results.items():
        m = r.metrics
        rows.append(
            (
                f"strategy-{s}",
                (
                    html.escape(s),
                    html.escape(m["outcome"]),
                    str(m["n_events"]),
                    _off_list(r),
                    f"{m['images_processed']} / {m['frames']}",
                    _num(m["t_final"]) if m["converged"] else "—",
                    _num(m["final_error_px"], "{:.3f}"),
                    _num(_prediction_error(r), "{:.1f}"),
                ),
            )
        )
    return _html_table(MOVING_HEAD, rows, "results moving")


class _Figures:
    """Saves each figure as a PNG in ``out`` and keeps its ``<img>`` element."""

    def __init__(self, out: Path):
        self.out = out
        self.html: list[str] = []

    def save(self, fig, file: str, caption: str) -> str:
        png = _png(fig)
        fig.clear()
        write_atomic(self.out / file, png)
        self.html.append(_img(png, file, caption))
        return self.html[-1]


def _experiment_section(name, section, title, seed_figs, seed_strategy, engine, strategies, figs: _Figures, bar):
    """One paper experiment: the 3D paths, the visibility margins and, per strategy, seed
    Fig. 7/11, Fig. 8, Fig. 9 and (for the seed's strategy) the hybrid time domain."""
    import ebvs_hybrid
    from ebvs_hybrid.report.figures import (
        border_margins,
        fig9,
        hybrid_time_domain,
        image_trajectories,
        trajectory_3d,
        velocities,
    )
    from ebvs_hybrid.scenario.definition import load_scenario

    sc = load_scenario(name)
    bar.set_description(f"reproduce {name}")
    results = {}
    for s in strategies:
        results[s] = ebvs_hybrid.simulate(sc, strategy=s, engine=engine)
        bar.update()
    body = [
        f"<h3>3D trajectory (seed Fig. {seed_figs[0]})</h3>",
        figs.save(
            trajectory_3d(results, sc),
            f"{name}_trajectory3d.png",
            f"{section}: 3D trajectory of the end-effector, all strategies, OFF pieces in red (seed Fig. {seed_figs[0]})",
        ),
    ]
    lost = [s for s, r in results.items() if r.outcome == "feature_left_image"]
    body += [
        "<h3>Visibility</h3>",
        figs.save(
            border_margins(results, sc),
            f"{name}_visibility.png",
            f"{section}: smallest distance of any feature to the image border, all strategies",
        ),
        f"<p>Runs that lost a feature: {html.escape(', '.join(lost)) if lost else 'no run'}.</p>",
    ]
    for s in strategies:
        r = results[s]
        mark = " — the seed's strategy for this experiment" if s == seed_strategy else ""
        body.append(f'<h3 id="{name}-{s}">Strategy {html.escape(s)}{html.escape(mark)}</h3>')
        body.append(
            figs.save(
                image_trajectories(r, sc),
                f"{name}_{s}_image.png",
                f"{section}, {s}: features in the image (seed Fig. {seed_figs[1]})",
            )
        )
        body.append(
            figs.save(
                velocities(r),
                f"{name}_{s}_velocity.png",
                f"{section}, {s}: end-effector velocity (base frame) beside the camera twist, ON/OFF "
                f"decisions (seed Fig. {seed_figs[2]})",
            )
        )
        if r.metrics["off_intervals"]:
            body.append(
                figs.save(
                    fig9(r),
                    f"{name}_{s}_fig9.png",
                    f"{section}, {s}: zoom on the end-effector's linear velocity with the detector's decisions "
                    "(seed Fig. 9)",
                )
            )
        if s == seed_strategy:
            body.append(
                figs.save(
                    hybrid_time_domain(r),
                    f"{name}_{s}_hybrid_time.png",
                    f"{section}, {s}: the hybrid time domain of the arc, j against t (flows and jumps, as "
                    "HyEQ draws it)",
                )
            )
    text = (
        f'<section id="{name}">\n<h2>{section} {html.escape(title)} (<code>{name}</code>)</h2>\n'
        f"<p>{html.escape(sc.description)}</p>\n"
        f"<p>Engine: <code>{engine}</code>; frame period {sc.frame_period:g} s; λ = {sc.lam:g}; "
        f"band {sc.regions.band:g} px, squares {sc.regions.square:g} px; "
        f"s* = {html.escape(str(sc.s_star.T.reshape(-1).round(1).tolist()))} px.</p>\n"
        f"{_table(results)}\n" + "\n".join(body) + "\n</section>"
    )
    return text, (section, sc, results)


def _comparison_section(paper, engine) -> str:
    body = [
        f"<p>Every strategy on both paper scenarios ({engine} engine). The prediction error is the "
        "largest ‖s<sub>ctrl</sub> − s‖<sub>∞</sub> over the samples where the law ran on predicted features "
        "(OFF_PREDICT, OFF_ODOMETRY); — where it never did.</p>",
        f'<p class="note">{DATA_LOAD_NOTE}</p>',
    ]
    for name, (section, sc, results) in paper.items():
        body += [f'<h3 id="comparison-{name}">{section} (<code>{name}</code>)</h3>', _comparison_table(results, sc)]
    return '<section id="comparison">\n<h2>All strategies side by side</h2>\n' + "\n".join(body) + "\n</section>"


def _sweep_section(out, sweep_runs, sweep_seed, sweep_scenarios, strategies, workers, bar) -> str:
    from ebvs_hybrid.analysis.sweep import LocalExecutor, sweep

    body = [
        f"<p>{sweep_runs} perturbed starts per scenario (joint perturbation N(0, σ²) with the "
        f"scenario's σ, seed {sweep_seed}; <code>ebvs_hybrid.analysis.sweep</code>) × every strategy on the "
        "sampled engine. Starts the scenario rejects (a joint beyond its limits, a feature outside "
        "the image) are counted apart and left out of the rates. Rows in "
        + ", ".join(f"<code>sweep_{html.escape(n)}.csv</code>" for n in sweep_scenarios)
        + ".</p>"
    ]
    with LocalExecutor(workers) as ex:
        for name in sweep_scenarios:
            bar.set_description(f"reproduce sweep {name}")
            rows = sweep(
                name,
                sweep_runs,
                sweep_seed,
                strategies,
                out / f"sweep_{name}.csv",
                executor=ex,
                progress=False,
                engine="sampled",
            )
            bar.update(sweep_runs * len(strategies))
            body += [
                f'<h3 id="sweep-{html.escape(name)}"><code>{html.escape(name)}</code></h3>',
                _sweep_table(rows, strategies),
            ]
    return '<section id="sweep">\n<h2>A small sweep: all strategies</h2>\n' + "\n".join(body) + "\n</section>"


def _robustness_section(out, scenario, runs, noise_levels, focal_errors, strategies, seed, bar) -> str:
    from ebvs_hybrid.scenario.definition import load_scenario

    bar.set_description(f"reproduce robustness {scenario}")
    rows = robustness_rows(scenario, noise_levels, focal_errors, runs, strategies, engine="sampled", seed=seed)
    bar.update(len(rows))
    file = f"robustness_{load_scenario(scenario).name}.csv"
    write_atomic(out / file, _rows_csv(rows, ROBUSTNESS_COLUMNS))
    body = [
        f"<p><code>{html.escape(scenario)}</code> on the sampled engine under pixel noise "
        "σ ∈ {" + ", ".join(f"{x:g}" for x in noise_levels) + "} px (Gaussian, i.i.d. per feature and "
        "frame, on the features the controller extracts; the event generator watches the true image) × "
        "focal-length error δ ∈ {" + ", ".join(f"{100 * x:+.0f} %" for x in focal_errors) + "} (the "
        "controller's f<sub>x</sub>, f<sub>y</sub> are (1 + δ) times the true ones, in L̂, VVS and the "
        f"prediction), {runs} start(s) each (the scenario's own start, then perturbed starts "
        "at half the scenario's σ; noise seed = start index). Converged means the <em>true</em> "
        f"features within the tolerance. Rows in <code>{html.escape(file)}</code>.</p>",
        _robustness_tables(
            rows, strategies, tuple(float(x) for x in noise_levels), tuple(float(x) for x in focal_errors)
        ),
    ]
    return (
        '<section id="robustness">\n<h2>Robustness: pixel noise and focal-length error</h2>\n'
        + "\n".join(body)
        + "\n</section>"
    )


def _moving_section(moving_target, engine, strategies, figs: _Figures, bar) -> str:
    import ebvs_hybrid
    from ebvs_hybrid.report.figures import image_trajectories
    from ebvs_hybrid.scenario.definition import load_scenario

    sc = load_scenario(moving_target)
    bar.set_description(f"reproduce {sc.name}")
    results = {}
    for s in strategies:
        results[s] = ebvs_hybrid.simulate(sc, strategy=s, engine=engine)
        bar.update()
    n0 = len(figs.html)
    figs.save(
        _motion_figure(results, sc),
        f"{sc.name}_motion.png",
        f"{sc.name}: the plate's displacement and the prediction error over time",
    )
    figs.save(
        image_trajectories(results["predict"], sc),
        f"{sc.name}_predict_image.png",
        f"{sc.name}, predict: features in the image (the plate moved while the controller predicted)",
    )
    summ = sc.target_motion.summary() if sc.target_motion is not None else None
    plate = (
        "<p>No target motion in this scenario.</p>"
        if summ is None
        else f"<p>The plate is pushed at t = {summ['push_time_s']:g} s at {summ['push_speed_mps']:g} m/s "
        f"(pymunk, Coulomb friction μ = {sc.target_motion.spec.friction:g}), bounces {summ['bounces']} "
        f"time(s) off the wall, stops at t = {_num(summ['stop_time_s'], '{:.3f}')} s, "
        f"{100 * summ['displacement_m']:.1f} cm from where it was "
        f"(≈ {sc.camera.fx * summ['displacement_m'] / sc.Z_star:.0f} px at the desired depth).</p>"
    )
    body = [
        f"<p>{html.escape(sc.description)}</p>",
        plate,
        _moving_table(results),
        "<p>A real event camera would see the plate move (its marks' edges fire events even in OFF); "
        "the modelled event generator only reports region crossings, so a strategy that predicts "
        "a static target and stops with every feature in OFF is never woken up.</p>",
        *figs.html[n0:],
    ]
    return (
        f'<section id="moving-target">\n<h2>Beyond the paper: a moving target (<code>{html.escape(sc.name)}</code>, '
        f"{engine} engine)</h2>\n" + "\n".join(body) + "\n</section>"
    )


def _page(engine, strategies, sections) -> str:
    import ebvs_hybrid
    from ebvs_hybrid.hybrid.strategies import plugin

    names = ", ".join(f"<b>{html.escape(s)}</b> ({html.escape(plugin(s).help or plugin(s).label)})" for s in strategies)
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>EBVS reproduction of the seed's §5 ({engine} engine)</title><style>{_CSS}</style></head><body>\n"
        f"<h1>Event-based visual servoing with features' prediction: reproduction of §5 (Fig. 6–11)</h1>\n"
        f"<p>Both paper experiments, each run with every strategy: {names}. Engine: "
        f"<code>{engine}</code>, ebvs_hybrid {ebvs_hybrid.__version__}. Events are the crossings that "
        f'flip "some feature is in an ON region" (E1…En as in the seed). After the experiments: all '
        f"strategies side by side with their data load, a small sweep, robustness to pixel noise and "
        f"focal-length error, and a moving target.</p>\n"
        f'<p class="note"><b>Deviations from the seed.</b> {DEVIATIONS}</p>\n'
        + "\n".join(sections)
        + "\n</body></html>\n"
    )


def reproduce(
    out_dir,
    engine="continuous",
    *,
    sweep_runs: int = 24,
    sweep_seed: int = 1,
    sweep_scenarios=("paper-5.1", "paper-5.2"),
    robustness_scenario: str = "paper-5.2",
    robustness_runs: int = 3,
    noise_levels=(0.0, 0.5, 1.0, 2.0),
    focal_errors=(-0.1, 0.0, 0.1),
    moving_target: str | None = "moving-target",
    workers: int = 1,
    progress: bool = False,
) -> Path:
    """Run ``paper-5.1`` and ``paper-5.2`` × every strategy on ``engine``, save every figure as
    PNG in ``out_dir`` and write ``out_dir/report.html`` (self-contained).

    Figures per experiment: the 3D end-effector paths of all strategies (seed Fig. 6 / 10)
    and, per strategy, the features in the image (Fig. 7 / 11), the end-effector velocity
    beside the camera twist (Fig. 8), the zoom with the detector's decisions (Fig. 9) and, for
    the seed's strategy, the hybrid time domain. Then the sections beyond the paper (module
    docstring): the side-by-side comparison with the data load; a sweep of ``sweep_runs``
    perturbed starts of each of ``sweep_scenarios`` (seed ``sweep_seed``, sampled engine,
    ``workers`` processes; 0 runs or no scenarios: no sweep); the robustness grid
    ``noise_levels`` (px) × ``focal_errors`` (relative) with ``robustness_runs`` starts of
    ``robustness_scenario`` (sampled engine; 0 runs: none); the ``moving_target`` scenario on
    ``engine`` (None: none). ``progress``: a tqdm bar on stderr naming the section. Returns
    the path of the report.
    """
    from tqdm import tqdm

    try:
        engine = Engine(engine).value
    except ValueError:
        raise ModelError("engine", engine, "one of " + ", ".join(e.value for e in Engine)) from None
    for key, val in (("sweep_runs", sweep_runs), ("robustness_runs", robustness_runs)):
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < 0:
            raise ModelError(key, val, "an integer >= 0")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ModelError("out_dir", str(out), "a directory (it exists and is a file)")
    out.mkdir(parents=True, exist_ok=True)
    strategies = [s.value for s in Strategy]
    do_sweep = bool(sweep_runs and sweep_scenarios)
    do_robust = bool(robustness_runs and noise_levels and focal_errors)
    total = len(strategies) * (len(EXPERIMENTS) + (moving_target is not None))
    total += do_sweep * sweep_runs * len(strategies) * len(sweep_scenarios)
    total += do_robust * robustness_runs * len(noise_levels) * len(focal_errors) * len(strategies)
    figs = _Figures(out)
    sections, paper = [], {}
    with tqdm(total=total, desc="reproduce", unit="run", disable=not progress, file=sys.stderr, leave=False) as bar:
        for name, section, title, seed_figs, seed_strategy in EXPERIMENTS:
            text, paper[name] = _experiment_section(
                name, section, title, seed_figs, seed_strategy, engine, strategies, figs, bar
            )
            sections.append(text)
        sections.append(_comparison_section(paper, engine))
        if do_sweep:
            sections.append(_sweep_section(out, sweep_runs, sweep_seed, sweep_scenarios, strategies, workers, bar))
        if do_robust:
            sections.append(
                _robustness_section(
                    out, robustness_scenario, robustness_runs, noise_levels, focal_errors, strategies, sweep_seed, bar
                )
            )
        if moving_target is not None:
            sections.append(_moving_section(moving_target, engine, strategies, figs, bar))
    report = out / "report.html"
    write_atomic(report, _page(engine, strategies, sections).encode("utf-8"))
    return report
