"""The basin map: how runs end over a G × G grid of offsets of two joints.

Start ``(a, b)`` of the grid, ``a, b = 0 … G-1``, is the scenario's start with joints ``I``
and ``J`` offset (the others at the scenario's start) ::

    q0_ab = q0 + radians(δ_a e_I + δ_b e_J),    δ_k = -R + 2R · k / (G - 1)   [deg]

Joints are numbered from 1, as the PA-10's joints and the sweep's ``dq1_deg … dq7_deg``
columns are. Run ``k = a·G + b`` is start ``(a, b)``; the runs go through the sweep's rows
(:func:`~ebvs_hybrid.analysis.sweep_rows.run_batch_rows`: on the sampled engine one
:func:`~ebvs_hybrid.engines.sampled.batch.simulate_batch` over the grid's starts, on the
continuous engine run by run), so a start the scenario rejects is an ``invalid_start`` cell.

``metric`` (:class:`Metric`) names what a map shows: the outcome, or the time to converge,
the number of events or the smallest border margin (the sweep's columns ``t_converge``,
``n_events``, ``min_border_margin_px``).

>>> grid_offsets(10.0, 3).tolist()
[-10.0, 0.0, 10.0]
>>> check_joints("2,4", 7)
(2, 4)
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from enum import Enum

import numpy as np

from ebvs_hybrid.analysis.sweep_rows import INVALID_START, run_batch_rows, scenario_key
from ebvs_hybrid.engines import Engine
from ebvs_hybrid.errors import ModelError

__all__ = [
    "BASIN_COLUMNS",
    "Basin",
    "Metric",
    "basin",
    "basin_csv",
    "check_grid",
    "check_joints",
    "check_range",
    "grid_offsets",
    "grid_starts",
    "most_grid",
]


class Metric(str, Enum):
    """What a basin map colours its cells by; the value is the row's column it reads."""

    OUTCOME = "outcome"
    TIME = "time"
    EVENTS = "events"
    MARGIN = "margin"

    @property
    def column(self) -> str:
        return {"outcome": "outcome", "time": "t_converge", "events": "n_events", "margin": "min_border_margin_px"}[
            self.value
        ]


#: The columns of ``basin.csv``: the strategy, the grid cell and its offsets, then how it ended.
BASIN_COLUMNS = [
    "strategy",
    "a",
    "b",
    "joint_i",
    "joint_j",
    "offset_i_deg",
    "offset_j_deg",
    "outcome",
    "converged",
    "t_converge",
    "n_events",
    "min_border_margin_px",
    "final_error_px",
    "invalid_reason",
]


@dataclass(frozen=True)
class Basin:
    """A basin map: ``cells[strategy]`` the rows of the G × G starts (run ``a·G + b``) of one
    strategy, each with its ``a``, ``b`` and offsets."""

    scenario: str
    joints: tuple[int, int]
    range_deg: float
    grid: int
    engine: str
    cells: dict
    desired_deg: tuple[float, float]  # the desired pose q* as offsets of joints I, J [deg]

    @property
    def offsets(self) -> np.ndarray:
        return grid_offsets(self.range_deg, self.grid)

    def values(self, strategy: str, metric: Metric) -> np.ndarray:
        """``(G, G)`` array, ``[a, b]`` the cell's value (the outcome's name for ``outcome``,
        a float otherwise, NaN where there is none: not converged, an invalid start)."""
        col = Metric(metric).column
        rows = self.cells[strategy]
        if col == "outcome":
            return np.array([r["outcome"] for r in rows], dtype=object).reshape(self.grid, self.grid)
        vals = [np.nan if r[col] is None or r["outcome"] == INVALID_START else float(r[col]) for r in rows]
        return np.array(vals, dtype=float).reshape(self.grid, self.grid)


def check_joints(text, n_joints: int, field: str = "joints") -> tuple[int, int]:
    """``"I,J"`` (or a pair) → two distinct joint numbers in ``1 … n_joints``."""
    allowed = f"two different joint numbers I,J in 1..{n_joints} (the PA-10's numbering, from 1)"
    parts = text.split(",") if isinstance(text, str) else list(text)
    try:
        i, j = (int(str(p).strip()) for p in parts)
    except (TypeError, ValueError):
        raise ModelError(field, text, allowed) from None
    if not (1 <= i <= n_joints and 1 <= j <= n_joints) or i == j:
        raise ModelError(field, text, allowed)
    return i, j


def check_range(value, field: str = "range") -> float:
    """The half-width ``R`` of the grid [deg]: a finite number in (0, 360]."""
    try:
        r = float(value)
    except (TypeError, ValueError):
        raise ModelError(field, value, "a number of degrees in (0, 360]") from None
    if isinstance(value, bool) or not np.isfinite(r) or not 0 < r <= 360:
        raise ModelError(field, value, "a number of degrees in (0, 360]")
    return r


def most_grid() -> int:
    """The largest ``G`` whose ``G²`` starts one batch holds at once
    (:func:`~ebvs_hybrid.engines.work.batch_capacity`; 1000 where the memory is unknown)."""
    from ebvs_hybrid.engines.work import batch_capacity

    cap = batch_capacity()
    return 1000 if cap is None else max(2, int(np.sqrt(cap)))


def check_grid(value, field: str = "grid") -> int:
    """``G``: an integer from 2 to :func:`most_grid`."""
    most = most_grid()
    allowed = f"an integer from 2 to {most} (G x G starts held at once)"
    try:
        g = int(value) if isinstance(value, str) else value
    except ValueError:
        raise ModelError(field, value, allowed) from None
    if isinstance(g, bool) or not isinstance(g, (int, np.integer)) or not 2 <= g <= most:
        raise ModelError(field, value, allowed)
    return int(g)


def grid_offsets(range_deg: float, grid: int) -> np.ndarray:
    """``δ_k = -R + 2R k / (G-1)``, ``k = 0 … G-1`` [deg]."""
    return np.linspace(-range_deg, range_deg, grid)


def grid_starts(q0: np.ndarray, joints: tuple[int, int], range_deg: float, grid: int) -> np.ndarray:
    """The ``(G², n)`` starts [rad], row ``a·G + b`` offset by ``δ_a`` on joint I, ``δ_b`` on J."""
    d = np.radians(grid_offsets(range_deg, grid))
    qs = np.repeat(np.asarray(q0, dtype=float)[None, :], grid * grid, axis=0)
    qs[:, joints[0] - 1] += np.repeat(d, grid)
    qs[:, joints[1] - 1] += np.tile(d, grid)
    return qs


def basin(
    scenario, joints, range_deg: float, grid: int, strategies, engine: str = "sampled", backend: str = "auto"
) -> Basin:
    """The basin map of ``scenario`` (a built-in name or a TOML path) over joints ``I, J``
    (1-based) offset by up to ``±range_deg`` on a ``grid × grid`` grid, for each strategy."""
    from ebvs_hybrid.analysis.sweep import parse_strategies
    from ebvs_hybrid.analysis.sweep_rows import cached_scenario
    from ebvs_hybrid.engines.work import check_work

    key = scenario_key(scenario)
    sc = cached_scenario(key)
    joints = check_joints(joints, sc.q0.shape[0])
    range_deg, grid = check_range(range_deg), check_grid(grid)
    strategies = parse_strategies(strategies)
    try:
        engine = Engine(engine).value
    except ValueError:
        raise ModelError("engine", engine, "one of " + ", ".join(e.value for e in Engine)) from None
    check_work(sc, engine)
    q0s = grid_starts(sc.q0, joints, range_deg, grid)
    d = grid_offsets(range_deg, grid)
    cells = {}
    for s in strategies:
        rows = run_batch_rows(key, list(range(grid * grid)), q0s, s, engine, backend)
        for k, r in enumerate(rows):
            a, b = divmod(k, grid)
            r.update(a=a, b=b, joint_i=joints[0], joint_j=joints[1], offset_i_deg=float(d[a]), offset_j_deg=float(d[b]))
        cells[s] = rows
    di, dj = (float(np.degrees(sc.q_star[j - 1] - sc.q0[j - 1])) for j in joints)
    return Basin(sc.name, joints, range_deg, grid, engine, cells, (di, dj))


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v) if isinstance(v, float) else str(v)


def basin_csv(b: Basin) -> str:
    """``basin.csv``: one line per (strategy, cell) with :data:`BASIN_COLUMNS` (floats as
    ``repr``, NaN as ``nan``, an empty count empty)."""
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(BASIN_COLUMNS)
    for rows in b.cells.values():
        for r in rows:
            w.writerow([_cell(r[c]) for c in BASIN_COLUMNS])
    return buf.getvalue()
