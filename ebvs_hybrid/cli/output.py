"""What the commands print and write: JSON (non-finite numbers as null), the trajectory and crossing CSVs, the demo table."""

from __future__ import annotations

import csv
import io
import json

import numpy as np

from ebvs_hybrid.errors import printable


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o).__name__)


def _finite(x):
    """JSON has no NaN: non-finite floats become null (numpy scalars and arrays, tuples too)."""
    if isinstance(x, np.ndarray):
        x = x.tolist()
    elif isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not np.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    return x


def dumps(obj) -> str:
    """``obj`` as strict JSON (``allow_nan=False``: a NaN left anywhere is an error, not output)."""
    return json.dumps(_finite(obj), default=_json_default, allow_nan=False)


def trajectory_csv(r) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    N = r.features.shape[2]
    n = r.q.shape[1]
    w.writerow(
        ["t", "j", "mode"]
        + [f"q{i + 1}" for i in range(n)]
        + [f"{c}{i + 1}" for i in range(N) for c in "uv"]
        + ["vx", "vy", "vz", "wx", "wy", "wz"]
        + [f"qd_cmd{i + 1}" for i in range(n)]
        + [f"qd{i + 1}" for i in range(n)]
    )
    commanded, performed = r.joint_rates()  # rad/s: the command and what the joints do (saturated)
    for k in range(len(r.t)):
        w.writerow(
            [repr(float(r.t[k])), int(r.j[k]), r.mode[k]]
            + [repr(float(x)) for x in r.q[k]]
            + [repr(float(x)) for x in r.features[k].T.reshape(-1)]
            + [repr(float(x)) for x in r.twist[k]]
            + [repr(float(x)) for x in commanded[k]]
            + [repr(float(x)) for x in performed[k]]
        )
    return buf.getvalue()


def crossings_csv(r) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["t", "j", "feature", "region", "direction", "event"])
    for c in r.crossings:
        w.writerow([repr(c.t), c.j, c.feature, c.region, c.direction, int(c.event)])
    return buf.getvalue()


TABLE_COLUMNS = [
    ("scenario", "scenario", "{}"),
    ("strategy", "strategy", "{}"),
    ("engine", "engine", "{}"),
    ("outcome", "outcome", "{}"),
    ("n_events", "events", "{}"),
    ("off_intervals", "OFF", "{}"),
    ("mode_switches", "switches", "{}"),
    ("images_processed", "images", "{}"),
    ("frames", "frames", "{}"),
    ("t_final", "t_final[s]", "{:.2f}"),
    ("final_error_px", "err[px]", "{:.3f}"),
    ("min_border_margin_px", "margin[px]", "{:.1f}"),
]


def format_table(rows) -> str:
    cells = [[h for _, h, _ in TABLE_COLUMNS]]
    for m in rows:
        # names come from the user's files: escape what a terminal would interpret
        cells.append([printable(fmt.format(m[k])) if m[k] is not None else "-" for k, _, fmt in TABLE_COLUMNS])
    widths = [max(len(r[i]) for r in cells) for i in range(len(TABLE_COLUMNS))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in cells)
