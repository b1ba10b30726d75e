"""Reproduce the seed's §5 (Fig. 6–11) as PNG figures and one self-contained HTML page.

:func:`reproduce` runs both paper scenarios (``paper-5.1``, ``paper-5.2``) with the three
strategies (``ibvs``, ``hold``, ``predict``) on one engine, saves every figure of
:mod:`ebvs_hybrid.figures` as PNG and writes ``report.html`` with the PNGs embedded as
``data:image/png;base64`` URIs (no external assets) and a results table per experiment.
Every file is written atomically (temporary file in the same directory, then ``os.replace``).

Example
-------
>>> from ebvs_hybrid.report import reproduce
>>> reproduce("out/reproduce", engine="sampled")  # doctest: +SKIP
PosixPath('out/reproduce/report.html')
"""

from __future__ import annotations

import base64
import html
import io
import os
import tempfile
from pathlib import Path

from .automaton import Strategy
from .engines import Engine
from .errors import ModelError
from .metrics import off_spans

__all__ = ["reproduce", "EXPERIMENTS", "write_bytes_atomic"]

#: ``(scenario, section, title, seed figures (3D, image, velocity), the seed's own strategy)``.
EXPERIMENTS = (
    ("paper-5.1", "§5.1", "Experiment without features' prediction", ("6", "7", "8–9"), "hold"),
    ("paper-5.2", "§5.2", "Experiment with features' prediction", ("10", "11", "8–9, which the seed shows for §5.1 only"), "predict"),
)

DEVIATIONS = (
    "The seed gives neither the target geometry nor the initial poses, so the project deviates "
    "from it in three documented ways. (1) The target is defined so that the desired features "
    "s* are exactly reachable: s* is back-projected at the desired depth Z* from the camera at "
    "the desired joints q*, so the desired pose exists and the error can go to zero. "
    "(2) The initial joint configurations were chosen by <code>analysis/design_initial_poses.py</code> "
    "(seeded random camera displacements from the desired pose, inverse kinematics, kept when the "
    "sampled engine reproduces the seed's qualitative behaviour: one feature in the border band at "
    "the start; E1–E6 and several OFF intervals with hold in §5.1; two events and one OFF interval "
    "with prediction in §5.2). (3) The prediction's path parameter is resolved so that "
    "α(τ=0) gives the start pose (the last real image) and the path tends to the desired pose as "
    "τ → ∞ (eq. 7–8 read literally put the end pose at α = 0, contradicting eq. 9)."
)


def write_bytes_atomic(path: Path, data: bytes):
    """Write a file whole or not at all (temporary file in the same directory, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; a report is meant to be read
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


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
    head = ("strategy", "outcome", "events (n)", "events", "OFF intervals", "images processed / frames",
            "time to converge [s]", "final error [px]")
    rows = ["<tr>" + "".join(f"<th>{h}</th>" for h in head) + "</tr>"]
    for strategy, r in results.items():
        m = r.metrics
        cells = (
            html.escape(strategy), html.escape(m["outcome"]), str(m["n_events"]), _event_list(r), _off_list(r),
            f"{m['images_processed']} / {m['frames']}",
            _fmt(m["t_final"], "{:.2f}") if m["converged"] else "— (not converged)",
            _fmt(m["final_error_px"]),
        )
        rows.append(f'<tr class="strategy-{html.escape(strategy)}">' + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    return '<table class="results">\n' + "\n".join(rows) + "\n</table>"


def _img(png: bytes, file: str, caption: str) -> str:
    b64 = base64.b64encode(png).decode("ascii")
    return (f'<figure><img id="{html.escape(Path(file).stem)}" alt="{html.escape(caption)}" '
            f'src="data:image/png;base64,{b64}"><figcaption>{html.escape(caption)} '
            f"(<code>{html.escape(file)}</code>)</figcaption></figure>")


_CSS = """
body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em}
table.results{border-collapse:collapse;font-size:.85em;margin:1em 0}
table.results th,table.results td{border:1px solid #bbb;padding:.3em .5em;vertical-align:top;text-align:left}
table.results th{background:#eee}
figure{display:inline-block;margin:.5em;vertical-align:top}figure img{max-width:100%;border:1px solid #ddd}
figcaption{font-size:.85em;color:#555}.note{background:#f7f7f0;border-left:4px solid #cc9;padding:.5em 1em}
"""


def reproduce(out_dir, engine="continuous") -> Path:
    """Run ``paper-5.1`` and ``paper-5.2`` × ``ibvs``/``hold``/``predict`` on ``engine``, save
    every figure as PNG in ``out_dir`` and write ``out_dir/report.html`` (self-contained).

    Figures per experiment: the 3D end-effector paths of all strategies (seed Fig. 6 / 10)
    and, per strategy, the features in the image (Fig. 7 / 11) and the camera velocity with
    the ON/OFF decisions (Fig. 8–9). Returns the path of the report.
    """
    import ebvs_hybrid
    from .figures import border_margins, image_trajectories, trajectory_3d, velocities
    from .scenario import load_scenario

    try:
        engine = Engine(engine).value
    except ValueError:
        raise ModelError("engine", engine, "one of " + ", ".join(e.value for e in Engine)) from None
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ModelError("out_dir", str(out), "a directory (it exists and is a file)")
    out.mkdir(parents=True, exist_ok=True)
    strategies = [s.value for s in Strategy]

    sections = []
    for name, section, title, seed_figs, seed_strategy in EXPERIMENTS:
        sc = load_scenario(name)
        results = {s: ebvs_hybrid.simulate(sc, strategy=s, engine=engine) for s in strategies}
        figs = []

        def save(fig, file, caption):
            png = _png(fig)
            fig.clear()
            write_bytes_atomic(out / file, png)
            figs.append(_img(png, file, caption))

        save(trajectory_3d(results, sc), f"{name}_trajectory3d.png",
             f"{section}: 3D trajectory of the end-effector, all strategies (seed Fig. {seed_figs[0]})")
        body = [f'<h3>3D trajectory (seed Fig. {seed_figs[0]})</h3>', figs[-1]]
        save(border_margins(results, sc), f"{name}_visibility.png",
             f"{section}: smallest distance of any feature to the image border, all strategies")
        lost = [s for s, r in results.items() if r.outcome == "feature_left_image"]
        body += ["<h3>Visibility</h3>", figs[-1],
                 f"<p>Runs that lost a feature: {html.escape(', '.join(lost)) if lost else 'none'}.</p>"]
        for s in strategies:
            r = results[s]
            n0 = len(figs)
            mark = " — the seed's strategy for this experiment" if s == seed_strategy else ""
            save(image_trajectories(r, sc), f"{name}_{s}_image.png",
                 f"{section}, {s}: features in the image (seed Fig. {seed_figs[1]})")
            save(velocities(r), f"{name}_{s}_velocity.png",
                 f"{section}, {s}: camera velocity and ON/OFF decisions (seed Fig. {seed_figs[2]})")
            body.append(f'<h3 id="{name}-{s}">Strategy {html.escape(s)}{html.escape(mark)}</h3>')
            body.extend(figs[n0:])
        sections.append(
            f'<section id="{name}">\n<h2>{section} {html.escape(title)} (<code>{name}</code>)</h2>\n'
            f"<p>{html.escape(sc.description)}</p>\n"
            f"<p>Engine: <code>{engine}</code>; frame period {sc.frame_period:g} s; λ = {sc.lam:g}; "
            f"band {sc.regions.band:g} px, squares {sc.regions.square:g} px; "
            f"s* = {html.escape(str(sc.s_star.T.reshape(-1).round(1).tolist()))} px.</p>\n"
            f"{_table(results)}\n" + "\n".join(body) + "\n</section>"
        )

    page = (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
        f"<title>EBVS reproduction of the seed's §5 ({engine} engine)</title><style>{_CSS}</style></head><body>\n"
        f"<h1>Event-based visual servoing with features' prediction: reproduction of §5 (Fig. 6–11)</h1>\n"
        f"<p>Both paper experiments, each run with the three strategies: <b>ibvs</b> (classical IBVS, "
        f"always ON), <b>hold</b> (event-based, the last velocity held in OFF; seed Fig. 2) and "
        f"<b>predict</b> (event-based with features' prediction in OFF; seed Fig. 5). Engine: "
        f"<code>{engine}</code>, ebvs_hybrid {ebvs_hybrid.__version__}. Events are the crossings that "
        f"flip \"some feature is in an ON region\" (E1…En as in the seed).</p>\n"
        f'<p class="note"><b>Deviations from the seed.</b> {DEVIATIONS}</p>\n'
        + "\n".join(sections) + "\n</body></html>\n"
    )
    report = out / "report.html"
    write_bytes_atomic(report, page.encode("utf-8"))
    return report
