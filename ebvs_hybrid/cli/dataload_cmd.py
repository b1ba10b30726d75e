"""The ``ebvs dataload`` command: the data load measured with the emulated event camera.

::

    ebvs dataload SCENARIO|FILE [--strategies S,S,...] [--out DIR] [--json]

One sampled run per strategy with the event camera in the loop
(:mod:`ebvs_hybrid.analysis.event_load`): a frame camera's every frame, the seed's scheme and
the event camera's AEDAT4 bytes side by side, the analytic estimate beside the emulated count
and their ratio. With ``--out``: ``dataload.json``, and per strategy ``events_<s>.aedat4``,
``event_rate_<s>.png`` (events per second, ON/OFF shaded) and ``accumulated_<s>.png`` (the
first OFF span's events as an image).
"""

from __future__ import annotations

from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.hybrid.automaton import Strategy

__all__ = ["add_dataload", "cmd_dataload"]

COLUMNS = (
    ("strategy", "strategy", "{}"),
    ("outcome", "outcome", "{}"),
    ("frame_camera_all_frames_bytes", "every frame [B]", "{:,}"),
    ("seed_scheme_bytes", "seed's scheme [B]", "{:,.0f}"),
    ("event_camera_bytes", "event camera [B]", "{:,}"),
    ("event_camera_events", "events", "{:,}"),
    ("analytic_events", "analytic events", "{:,.0f}"),
    ("events_ratio", "emulated/analytic", "{:.3f}"),
    ("bytes_ratio", "bytes emulated/analytic", "{:.3f}"),
    ("motion_wakes", "wakes", "{}"),
)


def _strategies(text: str) -> list[str]:
    names = [s.strip() for s in text.split(",") if s.strip()]
    allowed = [s.value for s in Strategy]
    for s in names:
        if s not in allowed:
            raise ModelError("--strategies", text, "comma-separated strategies among " + ", ".join(allowed))
    if not names:
        raise ModelError("--strategies", text, "comma-separated strategies among " + ", ".join(allowed))
    return names


def cmd_dataload(a):
    from ebvs_hybrid.analysis.event_load import event_load_row, with_event_camera
    from ebvs_hybrid.analysis.event_stream import write_events
    from ebvs_hybrid.cli.args import out_dir
    from ebvs_hybrid.cli.output import dumps
    from ebvs_hybrid.engines.api import simulate
    from ebvs_hybrid.files import atomic_files, write_atomic

    strategies = _strategies(a.strategies)
    out = out_dir(a.out)
    sc = with_event_camera(a.scenario)
    results = {s: simulate(sc, strategy=s, engine="sampled") for s in strategies}
    rows = [event_load_row(sc, s, result=r) for s, r in results.items()]
    if out is not None:
        from ebvs_hybrid.report.event_figures import accumulated_events, event_rate, figure_window

        with atomic_files(out) as stage:
            write_atomic(stage / "dataload.json", dumps(rows) + "\n")
            for s, r in results.items():
                write_events(stage / f"events_{s}.aedat4", r.extra["event_camera"].events(), r.extra["image_size"])
                event_rate(r).savefig(stage / f"event_rate_{s}.png", dpi=100)
                accumulated_events(r, *figure_window(r)).savefig(stage / f"accumulated_{s}.png", dpi=100)
    if a.json:
        print(dumps(rows))
    else:
        cells = [[h for _, h, _ in COLUMNS]]
        cells += [["-" if r[k] is None else f.format(r[k]) for k, _, f in COLUMNS] for r in rows]
        widths = [max(len(c[i]) for c in cells) for i in range(len(COLUMNS))]
        print("\n".join("  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in cells))
    return 0


def add_dataload(sub) -> None:
    """Add ``dataload`` to the ``ebvs`` sub-parsers ``sub``."""
    s = sub.add_parser(
        "dataload", help="data load per strategy: every frame, the seed's scheme, the emulated event camera (bytes)"
    )
    s.add_argument("scenario", help="a built-in name or a .toml file")
    s.add_argument("--strategies", default="ibvs,hold,predict,odometry", help="comma-separated; default the four")
    s.add_argument("--json", action="store_true", help="the rows as JSON")
    s.add_argument("--out", help="write dataload.json, the streams (AEDAT4) and the figures here")
    s.set_defaults(func=cmd_dataload)
