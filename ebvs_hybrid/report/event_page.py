"""The report's event-camera section: the data load measured and the blind modes woken.

:func:`event_camera_section` runs, on the sampled engine with the emulated event camera in the
loop (``[sensor] kind = "event-camera"``, :mod:`ebvs_hybrid.model.event_camera`):

- each strategy on a paper scenario, one row of
  :func:`~ebvs_hybrid.analysis.event_load.event_load_row` per strategy: a frame camera sending
  every frame, the seed's scheme (the frames taken in ON plus one message per region
  crossing) and the event camera's encoded AEDAT4 stream, beside the analytic estimate of
  :mod:`ebvs_hybrid.analysis.dataload` and the ratio emulated / analytic;
- the predicting strategies on the moving-target scenario with the frame camera and with the
  event camera: a gap above ``wake_px`` between the tracked marks and the believed features
  (:mod:`ebvs_hybrid.hybrid.wake`) wakes the blind mode;
- the figures of :mod:`ebvs_hybrid.report.event_figures` for the seed's strategy of the paper
  scenario (the events of its first OFF span as an image, events per second over the run) and
  for the moving target's first strategy (its events per second, with the wake).

Nothing is written here but the PNGs the section embeds (``write``, the runner's atomic writer).

Example
-------
>>> import pathlib, tempfile
>>> out = pathlib.Path(tempfile.mkdtemp())
>>> html = event_camera_section(out, "paper-5.2", ["ibvs"], "predict", None, ())
>>> "event-camera" in html and (out / "events_paper-5.2_predict_rate.png").exists()
True
"""

from __future__ import annotations

from pathlib import Path

from ebvs_hybrid.analysis.event_load import event_load_row, with_event_camera
from ebvs_hybrid.files import write_atomic
from ebvs_hybrid.report.event_figures import accumulated_events, event_rate, figure_window
from ebvs_hybrid.report.html import escape, figure_html, html_table, num
from ebvs_hybrid.report.paper_figures import Shot, shot

__all__ = ["event_camera_section", "LOAD_HEAD", "WAKE_HEAD"]

MB = 1e6

LOAD_HEAD = (
    "strategy",
    "outcome",
    "frame camera, every frame [MB]",
    "seed's scheme: frames in ON + crossings [MB]",
    "event camera, AEDAT4 [MB]",
    "events (emulated)",
    "events (analytic)",
    "emulated / analytic (events)",
    "emulated / analytic (bytes)",
    "motion wakes",
)

WAKE_HEAD = (
    "strategy",
    "frame camera: outcome",
    "final error [px]",
    "event camera: outcome",
    "final error [px]",
    "motion wakes",
)


def _load_rows(rows) -> str:
    cells = [
        (
            f"strategy-{r['strategy']}",
            (
                escape(r["strategy"]),
                escape(r["outcome"]),
                num(r["frame_camera_all_frames_bytes"] / MB),
                num(r["seed_scheme_bytes"] / MB),
                num(r["event_camera_bytes"] / MB, "{:.3f}"),
                str(r["event_camera_events"]),
                num(r["analytic_events"], "{:.0f}"),
                num(r["events_ratio"], "{:.3f}"),
                num(r["bytes_ratio"], "{:.3f}"),
                str(r["motion_wakes"]),
            ),
        )
        for r in rows
    ]
    return html_table(LOAD_HEAD, cells, "results event-load")


def _wake_rows(pairs) -> str:
    cells = []
    for s, frame, event in pairs:
        fm, em = frame.metrics, event.metrics
        wakes = int(event.extra["event_camera"].wakes)  # the sensor's own count (event_load's too)
        cells.append(
            (
                f"wake-{s}",
                (
                    escape(s),
                    escape(fm["outcome"]),
                    num(fm["final_error_px"], "{:.1f}"),
                    escape(em["outcome"]),
                    num(em["final_error_px"], "{:.1f}"),
                    str(wakes),
                ),
            )
        )
    return html_table(WAKE_HEAD, cells, "results event-wake")


def _shots(result, prefix: str, accumulated: bool) -> list[Shot]:
    out = [
        shot(
            event_rate(result),
            f"{prefix}_rate.png",
            f"{result.scenario} / {result.strategy} with the event camera: events per second, ON and OFF shaded",
        )
    ]
    if accumulated:
        t0, t1 = figure_window(result)
        out.append(
            shot(
                accumulated_events(result, t0, t1),
                f"{prefix}_accumulated.png",
                f"{result.scenario} / {result.strategy}: the events of [{t0:.2f}, {t1:.2f}) s as an image",
            )
        )
    return out


def event_camera_section(
    out: Path, scenario: str, strategies, seed_strategy: str, moving: str | None, moving_strategies, write=write_atomic
) -> str:
    """Run the section's simulations (sampled engine), write its PNGs into ``out`` and return
    its HTML: ``strategies`` (and ``seed_strategy``, whose figures are drawn) on ``scenario``,
    ``moving_strategies`` on ``moving`` with both sensors (None: no moving-target part)."""
    from ebvs_hybrid.engines.api import simulate
    from ebvs_hybrid.scenario.definition import load_scenario

    names = list(dict.fromkeys([*strategies, seed_strategy]))
    sc = with_event_camera(scenario)
    results = {s: simulate(sc, strategy=s, engine="sampled") for s in names}
    rows = [event_load_row(scenario, s, result=results[s]) for s in names]
    shots = _shots(results[seed_strategy], f"events_{sc.name}_{seed_strategy}", accumulated=True)
    ev = sc.sensor
    body = [
        f"<p>Sampled engine, the marks rendered as discs of {num(ev.mark_diameter_m * 1e3, '{:.0f}')} mm "
        f"(contrast {num(ev.mark_contrast, '{:.2f}')}) and an event each time a pixel's log intensity moves by "
        f"C = {num(ev.contrast_threshold, '{:.2f}')} (ESIM's model, rendered every "
        f"{num(ev.render_step_s * 1e3, '{:.1f}')} ms), the stream encoded as AEDAT4 by dv-processing. "
        "The analytic estimate counts 2·D·levels events per pixel of path of each mark; the emulation "
        "counts a few per cent fewer: pixels near a disc's sides, where the edge passes obliquely, are only "
        "partly covered and fire fewer levels, and D changes over the run. 1 MB = 10<sup>6</sup> bytes.</p>",
        f'<h3 id="event-load-{escape(sc.name)}">Data load on <code>{escape(sc.name)}</code></h3>',
        _load_rows(rows),
    ]
    if moving is not None and moving_strategies:
        msc = load_scenario(moving)
        mev = with_event_camera(moving)
        pairs = [
            (s, simulate(msc, strategy=s, engine="sampled"), simulate(mev, strategy=s, engine="sampled"))
            for s in moving_strategies
        ]
        body += [
            f'<h3 id="event-wake-{escape(msc.name)}">Waking the blind modes on <code>{escape(msc.name)}</code></h3>',
            f"<p>In OFF the controller compares the marks the event tracker follows with the features it "
            f"believes (held, predicted or from odometry); a gap above wake_px = {num(mev.sensor.wake_px, '{:g}')} px "
            "is an event to ON (region <code>motion</code>). The believed features move with the arm's own "
            "motion, so a static target does not wake them (the motion wakes of the paper run above).</p>",
            _wake_rows(pairs),
        ]
        shots += _shots(pairs[0][2], f"events_{msc.name}_{pairs[0][0]}", accumulated=False)
    for s in shots:
        write(out / s.file, s.png)
    body += [figure_html(s.png, s.file, s.caption) for s in shots]
    return '<section id="event-camera">\n<h2>An event camera in the loop</h2>\n' + "\n".join(body) + "\n</section>"
