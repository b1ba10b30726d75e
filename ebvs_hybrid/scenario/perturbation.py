"""Monte Carlo perturbations of a scenario's initial joints.

Run ``i`` of an ``n``-run study starts at ``q0 + Δq_i`` with ``Δq_i ~ N(0, (scale ·
joint_sigma_deg)² I)`` per joint (degrees; ``joint_sigma_deg`` from the scenario's
``[perturbation]`` table), drawn from child ``i`` of ``np.random.SeedSequence(seed)``: a row
depends only on ``(seed, i)``, not on ``n`` nor on who executes it. Used by the sweeps
(:mod:`ebvs_hybrid.analysis.sweep`) and the batch engine (:mod:`ebvs_hybrid.engines.sampled.batch`).

A drawn start may be one the scenario rejects: a joint beyond its limits, a point of the
target behind the camera, a feature outside the image (the paper scenarios start with the
features near the border, so about a third of their N(0, (2°)²) draws leave the image).
:func:`invalid_reason` says which, in words; :func:`draw_valid_perturbations` redraws such a
start, attempt ``a ≥ 1`` of run ``i`` from ``SeedSequence(seed, spawn_key=(i, a))``, at most
``attempts`` draws in all (the first is :func:`draw_perturbations`' row ``i``), so run ``i``
still depends only on ``(seed, i)``. The starts are then drawn from the normal conditioned on
being valid (a truncated normal), which is what a study of the valid starts wants. The draws
and the checks are made for all runs at once, attempt by attempt: the starts run-by-run
drawing would give, at a small part of a batch's cost.

Example
-------
>>> from ebvs_hybrid.scenario.definition import load_scenario
>>> sc = load_scenario("paper-5.1")
>>> d = draw_valid_perturbations(sc, 20, 1)
>>> int((d.attempts > 1).sum()), int(d.invalid.sum())  # redrawn runs, runs still invalid
(7, 0)
>>> invalid_reason(sc, sc.q0 + np.radians(draw_perturbations(sc, 20, 1)[0]))
'feature 4 outside the image (u = 339.4, v = 539.6 px; the image is 640 × 480 px)'
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.model import geometry as sm

__all__ = ["draw_perturbations", "draw_valid_perturbations", "draw_valid_range", "invalid_reason", "Draws", "ATTEMPTS"]

#: Draws per run, the first included, before a sweep keeps an invalid start (as a row that
#: says why): with a third of the draws invalid, 20 leave one run in ~3·10⁹ invalid.
ATTEMPTS = 20


def _check_n(n, lo: int = 1, field: str = "n"):
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < lo:
        raise ModelError(field, n, f"an integer >= {lo}")
    return int(n)


def _check_seed(seed):
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ModelError("seed", seed, "an integer >= 0")
    return int(seed)


def check_scale(scale):
    try:
        x = float(scale)
    except (TypeError, ValueError):
        raise ModelError("scale", scale, "a finite number >= 0") from None
    if not (np.isfinite(x) and x >= 0):
        raise ModelError("scale", scale, "a finite number >= 0")
    return x


def draw_perturbations(scenario, n: int, seed: int, scale: float = 1.0) -> np.ndarray:
    """The ``(n, 7)`` joint perturbations in **degrees** of an ``n``-run sweep (see the
    module docstring for the distribution). Row ``i`` depends only on ``(seed, i)`` and the
    scenario's ``joint_sigma_deg``; ``scale`` multiplies that standard deviation.
    Add ``np.radians(row)`` to ``scenario.q0`` to get the start."""
    from ebvs_hybrid.scenario.definition import load_scenario

    sc = load_scenario(scenario)
    n = _check_n(n)
    seed = _check_seed(seed)
    scale = check_scale(scale)
    sigma = scale * float(sc.joint_sigma_deg)
    dim = sc.q0.shape[0]
    return _spawned_normals(seed, n, dim) * sigma


def invalid_reason(scenario, q0) -> str | None:
    """Why ``scenario.replace(q0=q0)`` rejects the start ``q0`` (radians), in words, or None
    when it accepts it. The checks are the start-dependent ones of the scenario's validation,
    with the same inequalities: every joint strictly inside its limits, every point of the
    target more than 1 cm in front of the camera, every feature strictly inside the image.

    >>> from ebvs_hybrid.scenario.definition import load_scenario
    >>> sc = load_scenario("paper-5.1")
    >>> invalid_reason(sc, sc.q0) is None
    True
    >>> invalid_reason(sc, sc.q0 + np.radians([0, 95, 0, 0, 0, 0, 0]))
    'joint 2 at 96.0° beyond [-91, 91]°'
    """
    q = np.asarray(q0, dtype=float)
    if q.shape != scenario.q0.shape or not np.all(np.isfinite(q)):
        return f"not {scenario.q0.size} finite joint angles"
    lo, hi = scenario.robot.qlim
    for j in np.flatnonzero((q <= lo) | (q >= hi)):
        return f"joint {j + 1} at {np.degrees(q[j]):.1f}° beyond [{np.degrees(lo[j]):.0f}, {np.degrees(hi[j]):.0f}]°"
    P_c0 = sm.transform_points(sm.inv(scenario.robot.fkine(q) @ scenario.eMc) @ scenario.wMo, scenario.P_o)
    for k in np.flatnonzero(P_c0[2] <= 0.01):
        return f"point {k + 1} behind the camera (depth {P_c0[2, k]:.3f} m, at least 0.01 m needed)"
    cam = scenario.camera
    uv0 = cam.project(P_c0)
    for k in np.flatnonzero(cam.border_margin(uv0) <= 0):
        return (
            f"feature {k + 1} outside the image (u = {uv0[0, k]:.1f}, v = {uv0[1, k]:.1f} px; "
            f"the image is {cam.width:g} × {cam.height:g} px)"
        )
    return None


class Draws(NamedTuple):
    """The perturbations of a sweep after redrawing: ``dq`` ``(n, dof)`` degrees, ``attempts``
    ``(n,)`` the draws each run took (1: its first draw was valid), ``invalid`` ``(n,)`` the
    runs still invalid after :data:`ATTEMPTS` draws (they keep their first draw)."""

    dq: np.ndarray
    attempts: np.ndarray
    invalid: np.ndarray

    @property
    def redraws(self) -> int:
        """The draws beyond the first, over all runs."""
        return int(self.attempts.sum() - self.attempts.size)


def draw_valid_perturbations(scenario, n: int, seed: int, scale: float = 1.0, attempts: int = ATTEMPTS) -> Draws:
    """:func:`draw_perturbations`, each start the scenario rejects redrawn (attempt ``a`` of
    run ``i`` from ``SeedSequence(seed, spawn_key=(i, a))``) until valid or ``attempts``
    draws are spent; a run that never draws a valid start keeps its first draw (and is an
    ``invalid_start`` row of the sweep). Row ``i`` depends only on ``(seed, i)``.

    For a scenario given by name or path the last few results are kept (read-only arrays), so
    a caller that wants the counts of a sweep it just ran (``ebvs sweep``'s summary line) gets
    them without drawing again."""
    if isinstance(attempts, bool) or not isinstance(attempts, (int, np.integer)) or attempts < 1:
        raise ModelError("attempts", attempts, "an integer >= 1")
    args = (_check_n(n), _check_seed(seed), check_scale(scale), int(attempts))
    if isinstance(scenario, (str, Path)):
        path = Path(scenario)
        stamp = path.stat().st_mtime_ns if path.suffix == ".toml" and path.is_file() else 0  # a file edited: drawn anew
        return _cached_draws(str(scenario), stamp, *args)
    return _draw_valid(scenario, *args)


@functools.lru_cache(maxsize=2)
def _cached_draws(key: str, stamp: int, n: int, seed: int, scale: float, attempts: int) -> Draws:
    d = _draw_valid(key, n, seed, scale, attempts)
    for a in d:
        a.flags.writeable = False
    return d


def draw_valid_range(scenario, start: int, stop: int, seed: int, scale: float = 1.0, attempts: int = ATTEMPTS) -> Draws:
    """Rows ``start … stop-1`` of :func:`draw_valid_perturbations` (of any ``n >= stop``),
    drawn on their own: a sweep draws each chunk of runs where it runs it, never all at once.

    >>> from ebvs_hybrid.scenario.definition import load_scenario
    >>> sc = load_scenario("paper-5.1")
    >>> bool(np.array_equal(draw_valid_range(sc, 5, 9, 1).dq, draw_valid_perturbations(sc, 20, 1).dq[5:9]))
    True
    """
    from ebvs_hybrid.scenario.definition import load_scenario

    start, stop = _check_n(start, 0, "start"), _check_n(stop, 0, "stop")
    if stop < start:
        raise ModelError("stop", stop, f"an integer >= start ({start})")
    return _draw_runs(load_scenario(scenario), np.arange(start, stop), _check_seed(seed), check_scale(scale), attempts)


def _draw_valid(scenario, n: int, seed: int, scale: float, attempts: int) -> Draws:
    from ebvs_hybrid.scenario.definition import load_scenario

    return _draw_runs(load_scenario(scenario), np.arange(n), seed, scale, attempts)


def _draw_runs(sc, runs: np.ndarray, seed: int, scale: float, attempts: int) -> Draws:
    """The redraws of :func:`draw_valid_perturbations` for the runs ``runs``, attempt by
    attempt over all the runs still invalid (attempt ``a`` of run ``i`` from
    ``SeedSequence(seed, spawn_key=(i, a))``, as run by run: the same starts)."""
    sigma = scale * float(sc.joint_sigma_deg)
    dq = _normals(seed, runs[:, None], sc.q0.shape[0]) * sigma
    tries = np.ones(len(runs), dtype=int)
    todo = np.flatnonzero(~_accepted(sc, sc.q0 + np.radians(dq)))
    for a in range(1, attempts):
        if not todo.size:
            break
        tries[todo] += 1
        d = _normals(seed, np.stack([runs[todo], np.full_like(todo, a)], axis=1), dq.shape[1]) * sigma
        ok = _accepted(sc, sc.q0 + np.radians(d))
        dq[todo[ok]] = d[ok]
        todo = todo[~ok]
    bad = np.zeros(len(runs), dtype=bool)
    bad[todo] = True
    return Draws(dq, tries, bad)


#: Rows of :func:`_accepted` computed at once (its stacked poses: ~1 kB a row).
_CHUNK = 8192


def _accepted(sc, qs: np.ndarray) -> np.ndarray:
    """``invalid_reason(sc, q) is None`` for each row ``q`` of ``qs`` ``(m, dof)`` (radians),
    all rows at once: the same checks with the same inequalities, on stacked poses
    (:meth:`~ebvs_hybrid.model.robot.DHRobot.flange_poses`). Those round differently from
    :func:`invalid_reason`'s, so a row whose nearest point's depth is within 1e-6 m of
    0.01 m, or whose feature nearest the border is within 1e-6 px of it (or not finite), is
    decided by :func:`invalid_reason` itself: the answer is its answer, bit for bit.

    >>> from ebvs_hybrid.scenario.definition import load_scenario
    >>> sc = load_scenario("paper-5.1")
    >>> _accepted(sc, sc.q0 + np.radians([[0, 0, 0, 0, 0, 0, 0], [0, 95, 0, 0, 0, 0, 0]])).tolist()
    [True, False]
    """
    qs = np.asarray(qs, dtype=float)
    lo, hi = sc.robot.qlim
    ok = np.all(np.isfinite(qs), axis=1) & ~np.any(qs <= lo, axis=1) & ~np.any(qs >= hi, axis=1)
    P_w = sm.transform_points(sc.wMo, sc.P_o)  # the target's points in the base frame
    for start in range(0, len(qs), _CHUNK):
        rows = start + np.flatnonzero(ok[start : start + _CHUNK])
        if not rows.size:
            continue
        wMc = sc.robot.flange_poses(qs[rows].T) @ sc.eMc
        cRw = wMc[:, :3, :3].transpose(0, 2, 1)
        P_c = cRw @ (P_w[None] - wMc[:, :3, 3:4])  # (rows, 3, points)
        with np.errstate(divide="ignore", invalid="ignore"):
            zmin = P_c[:, 2].min(axis=1)
            uv = sc.camera.project(P_c.transpose(1, 0, 2).reshape(3, -1))
            margin = sc.camera.border_margin(uv).reshape(len(rows), -1).min(axis=1)
            in_front = zmin > 0.01
            close = ~np.isfinite(zmin) | (np.abs(zmin - 0.01) < 1e-6)
            close |= in_front & (~np.isfinite(margin) | (np.abs(margin) < 1e-6))
        ok[rows] = in_front & (margin > 0)
        for i in rows[close]:
            ok[i] = invalid_reason(sc, qs[i]) is None
    return ok


def _spawned_normals(seed: int, n: int, dim: int) -> np.ndarray:
    """``np.random.default_rng(child).normal(0.0, 1.0, dim)`` for each child of
    ``np.random.SeedSequence(seed).spawn(n)``, as an ``(n, dim)`` array (child ``i`` is
    ``SeedSequence(seed, spawn_key=(i,))``: :func:`_normals` with the keys ``(i,)``)."""
    return _normals(seed, np.arange(n)[:, None], dim)


def _normals(seed: int, keys: np.ndarray, dim: int) -> np.ndarray:
    """``np.random.default_rng(np.random.SeedSequence(seed, spawn_key=k)).normal(0.0, 1.0,
    dim)`` for each row ``k`` of the spawn keys ``keys`` ``(m, L)`` (integers below 2³²), as
    an ``(m, dim)`` array. The PCG64 states come from SeedSequence's hash, computed for all
    rows at once on uint32 arrays (numpy's algorithm, whose streams numpy keeps stable); each
    row is then drawn by one generator set to that state. The first and last rows are checked
    against numpy's own objects; on any difference every row is drawn the slow way."""
    keys = np.asarray(keys)
    n = len(keys)
    out = np.empty((n, dim))
    if n == 0:
        return out

    def numpy_row(i):
        key = tuple(int(k) for k in keys[i])
        return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key)).normal(0.0, 1.0, dim)

    def slow():
        for i in range(n):
            out[i] = numpy_row(i)
        return out

    try:
        words = _child_state_words(seed, keys)
    except Exception:
        return slow()
    bg = np.random.PCG64(0)
    gen = np.random.Generator(bg)
    mult = (2549297995355413924 << 64) + 4865540595714422341
    mask = (1 << 128) - 1
    hi_s, lo_s, hi_i, lo_i = (words[:, c].tolist() for c in range(4))
    words_state = {"state": 0, "inc": 0}
    state: Any = {"bit_generator": "PCG64", "state": words_state, "has_uint32": 0, "uinteger": 0}
    for i in range(n):  # pcg64_set_seed: state 0, inc = 2·initseq + 1, step, += initstate, step
        inc = ((((hi_i[i] << 64) | lo_i[i]) << 1) | 1) & mask
        st = (inc * 1) & mask  # 0 · mult + inc
        st = (st + ((hi_s[i] << 64) | lo_s[i])) & mask
        st = (st * mult + inc) & mask
        words_state["state"], words_state["inc"] = st, inc
        bg.state = state
        out[i] = gen.normal(0.0, 1.0, dim)
    for i in {0, n - 1}:
        if not np.array_equal(numpy_row(i), out[i]):
            return slow()
    return out


def _child_state_words(seed: int, keys) -> np.ndarray:
    """``SeedSequence(seed, spawn_key=k).generate_state(4, np.uint64)`` for each row ``k`` of
    the spawn keys ``keys`` ``(m, L)`` (integers below 2³²; an integer ``n`` is the keys
    ``(i,)`` of ``SeedSequence(seed).spawn(n)``), ``(m, 4)`` (numpy's SeedSequence: pool of
    4 words, hashmix / mix, then the output hash)."""
    M32 = 0xFFFFFFFF
    INIT_A, MULT_A, INIT_B, MULT_B = 0x43B0D7E5, 0x931E8875, 0x8B51F9DD, 0x58F38DED
    MIX_L, MIX_R = 0xCA01F9DD, 0x4973F715
    seed = int(seed)
    if seed < 0:
        raise ValueError("negative seed")
    run = []
    while True:
        run.append(seed & M32)
        seed >>= 32
        if not seed:
            break
    run += [0] * max(0, 4 - len(run))
    keys = np.arange(keys)[:, None] if isinstance(keys, (int, np.integer)) else np.asarray(keys)
    if keys.ndim != 2 or keys.shape[1] < 1 or (keys.size and (keys.min() < 0 or keys.max() > M32)):
        raise ValueError("spawn keys not an (m, L) array of integers below 2**32")
    n = len(keys)
    u32 = np.uint32
    entropy = [np.full(n, w, dtype=u32) for w in run] + [keys[:, c].astype(u32) for c in range(keys.shape[1])]
    hc = [INIT_A]

    def hashmix(value):
        value = value ^ u32(hc[0])
        hc[0] = (hc[0] * MULT_A) & M32
        value = value * u32(hc[0])
        return value ^ (value >> u32(16))

    def mix(x, y):
        r = u32(MIX_L) * x - u32(MIX_R) * y
        return r ^ (r >> u32(16))

    with np.errstate(over="ignore"):
        pool = [hashmix(entropy[i]) for i in range(4)]
        for i_src in range(4):
            for i_dst in range(4):
                if i_src != i_dst:
                    pool[i_dst] = mix(pool[i_dst], hashmix(pool[i_src]))
        for i_src in range(4, len(entropy)):
            for i_dst in range(4):
                pool[i_dst] = mix(pool[i_dst], hashmix(entropy[i_src]))
        h = INIT_B
        state = []
        for i_dst in range(8):
            d = pool[i_dst % 4] ^ u32(h)
            h = (h * MULT_B) & M32
            d = d * u32(h)
            state.append(d ^ (d >> u32(16)))
    lo = np.stack(state[0::2], axis=1).astype(np.uint64)
    hi = np.stack(state[1::2], axis=1).astype(np.uint64)
    return lo | (hi << np.uint64(32))  # little-endian pairs of words
