"""The maths is written once: perturb each piece's one definition and every backend of both
engines changes, and changes alike.

For each piece of :data:`ebvs_hybrid.hybrid.pieces.PIECES` the test replaces the function in its
module by a perturbed one (a small, smooth change of its output), drops every cache of a
traced kernel, and runs the same short run on the sampled engine (reference and compiled
backends) and on the continuous engine (reference and compiled). Each backend's run must
differ from the unperturbed one, and the backends of an engine must still agree with each
other (outcome, event sequence, final error). A backend with its own copy of a piece would
keep the old numbers and fail. The kernels are traced afresh and run by CasADi's virtual
machine (``EBVS_JIT=0``: the same instructions the C compiler would get, no compile).
"""

from __future__ import annotations

import numpy as np
import pytest

import ebvs_hybrid
from ebvs_hybrid.hybrid import automaton, pieces
from ebvs_hybrid.jit.ops import mul
from ebvs_hybrid.model.sensor import SensorModel
from ebvs_hybrid.servo import control
from ebvs_hybrid.servo.uncertainty import Uncertainty

# One worker runs the file: the unperturbed runs (_BASE) are made once.
pytestmark = pytest.mark.xdist_group("test_one_model")


def _scale(x, c):
    """``c x`` for a scalar, an array, or nested lists of them (CasADi's rows)."""
    if isinstance(x, (list, tuple)):
        return [_scale(y, c) for y in x]
    return mul(c, x) if not isinstance(x, np.ndarray) else c * x


def _perturbed(name, f):
    """A perturbed version of the piece ``name`` (its signature and output types kept)."""
    if name == "camera chain":
        return lambda ops, links, cMe, q: f(ops, links, cMe, [q[0] + 2e-3, *list(q)[1:]])
    if name == "projection":
        return lambda xi, X, Y, Z: (lambda uv: (uv[0] + 0.75, uv[1]))(f(xi, X, Y, Z))
    if name == "interaction matrix":
        return lambda xi, u, v, Z: _scale(f(xi, u, v, Z), 1.25)
    if name == "L̂ choice":
        return lambda ops, interaction, L, L_star: _scale(f(ops, interaction, L, L_star), 1.25)
    if name == "control law":

        def law(*a):
            v, ok = f(*a)
            return (_scale(v, 0.8) if not isinstance(v, np.ndarray) else 0.8 * v), ok

        return law
    if name == "adaptive gain":
        return lambda ops, k0, k_inf, slope0, x: mul(1.1, f(ops, k0, k_inf, slope0, x))
    if name == "pixel noise":

        def measured(ops, s, noise):
            m = f(ops, s, noise)
            if isinstance(m, np.ndarray):
                m = m.copy()
                m.flat[0] += 0.5  # u1
                return m
            return [m[0] + 0.5, *m[1:]]

        return measured
    if name == "depth estimate":
        return lambda ops, Z, scale: f(ops, Z, 1.1 * scale)
    if name == "switch smoothing":
        return lambda ops, mu, tau, v, v_offset: f(ops, 0.5 * mu, tau, v, v_offset)
    if name == "joint rates":

        def rates(*a, **k):
            qd, ok = f(*a, **k)
            return (_scale(qd, 0.9) if not isinstance(qd, np.ndarray) else 0.9 * qd), ok

        return rates
    if name == "speed limits":
        return lambda ops, qd, qd_max, mode: _scale(list(f(ops, qd, qd_max, mode)), 0.9)
    if name == "rate ratio":
        return lambda ops, qd, qd_max: mul(1.1, f(ops, qd, qd_max))
    if name == "servo rate":
        return lambda ops, w, c, lag_s, qdd_max: f(ops, w, c, 1.5 * lag_s, qdd_max)
    if name == "servo step":
        return lambda ops, w0, c, h, lag_s, qdd_max: f(ops, w0, c, h, 1.5 * lag_s, qdd_max)
    if name == "prediction path":
        return lambda ops, pp, alpha, cl: (lambda Rt: (Rt[0], [Rt[1][0] + 0.01 * alpha, *Rt[1][1:]]))(
            f(ops, pp, alpha, cl)
        )
    if name == "planned path":
        return lambda ops, pp, alpha, delta, cl=False: (lambda Rt: (Rt[0], [Rt[1][0] + 0.01 * alpha, *Rt[1][1:]]))(
            f(ops, pp, alpha, delta, cl)
        )
    if name == "odometry prediction":
        return lambda ops, links, cMe, q, wP: (lambda P: ([P[0][0] + 2e-3, *P[0][1:]], P[1], P[2]))(
            f(ops, links, cMe, q, wP)
        )
    if name == "target pose":
        return lambda ops, R0, p0, x, y, theta: f(ops, R0, p0, mul(1.5, x), mul(1.5, y), theta)
    if name == "held twist":
        return lambda cRw, c_pe, v_e: _scale(f(cRw, c_pe, v_e), 0.85)
    if name == "guards":
        return lambda ops, size, band, half, u, v, us, vs: (lambda g: (g[0] + 6.0, *g[1:]))(
            f(ops, size, band, half, u, v, us, vs)
        )
    if name == "membership":
        return lambda ops, member, guard, eps: f(ops, member, guard, eps + 4.0)
    if name == "wake margin":
        return lambda ops, wake_px, s, s_ego: f(ops, wake_px, s, s_ego) - 1.0  # wakes 1 px earlier
    raise AssertionError(f"no perturbation for piece {name!r}")


# The run that exercises each piece (its strategy and options use it) and the engines it acts
# on: the membership's dead zone is the sampled engine's (the continuous engine locates roots).
ADAPTIVE = {"adaptive_gain": (0.3, 0.08, 0.004)}
WAKE_RUN = {
    "sensor": SensorModel(kind="event-camera", wake_px=2.0),
    "uncertainty": Uncertainty(emc_translation_error_m=(0.01, 0.0, 0.0)),
}
RUNS = {
    "adaptive gain": ("paper-5.1", "hold", ("sampled", "continuous"), ADAPTIVE),
    "switch smoothing": ("paper-5.1", "hold", ("sampled", "continuous"), {"smooth_mu": 10.0}),
    # each frame's noise an input: of the frame kernel, of the flow kernel at each evaluation time
    "pixel noise": (
        "paper-5.2",
        "predict",
        ("sampled", "continuous"),
        {"uncertainty": Uncertainty(pixel_noise_px=0.5)},
    ),
    "prediction path": ("paper-5.2", "predict", ("sampled", "continuous")),
    "held twist": ("paper-5.1", "hold", ("sampled", "continuous")),
    "odometry prediction": ("paper-5.1", "odometry", ("sampled", "continuous")),
    "planned path": ("paper-5.1", "predict-fov", ("sampled", "continuous")),
    "membership": ("paper-5.1", "hold", ("sampled",)),
    # a wake on a static target: the controller's hand-eye is 1 cm off, so its belief drifts
    "wake margin": ("paper-5.2", "predict", ("sampled", "continuous"), WAKE_RUN),
    "target pose": ("moving-target", "ibvs", ("sampled", "continuous")),  # ON while the plate slides
    # the servo's ODE is the continuous engine's (a lag alone: with the acceleration limit's clip
    # the step control is rounding-sensitive, tests/test_continuous_backends.py), its exact step
    # over a held frame the sampled engine's (with the limit)
    "servo rate": ("paper-5.1", "hold", ("continuous",), {"lag_s": 0.02}),
    "servo step": ("paper-5.1", "hold", ("sampled",), {"lag_s": 0.02, "acceleration": True}),
}
DEFAULT_RUN = ("paper-5.1", "hold", ("sampled", "continuous"))


def _fresh_kernels():
    from ebvs_hybrid.engines.codegen import flow_library, frame_kernel
    from ebvs_hybrid.servo import vvs

    vvs.VVSStep._cache.clear()  # its projection and interaction rows are the pieces' too
    frame_kernel._kernel_for.cache_clear()
    frame_kernel._BY_SCENARIO.clear()
    flow_library._kernel_for.cache_clear()
    control._L_STAR.clear()
    automaton._GOAL_POSES.clear()


def _summary(r):
    return r.outcome, [(c.feature, c.region, c.direction, c.event) for c in r.crossings]


def _runs(name, strategy, engines, options=None):
    sc = ebvs_hybrid.load_scenario(name).replace(t_max=1.5, **(options or {}))
    return {
        (e, b): ebvs_hybrid.simulate(sc, strategy=strategy, engine=e, backend=b)
        for e in engines
        for b in ("reference", "compiled")
    }


_BASE: dict = {}


def _fingerprint(r):
    """The run's end and its recorded command rate ratio (what the engine's backend computed
    at its samples: the speed-limit metrics read it)."""
    return np.concatenate([np.ravel(r.q[-1]), np.ravel(r.features[-1]), [r.t_final, r.metrics["max_joint_rate_ratio"]]])


@pytest.mark.parametrize("piece", pieces.PIECES, ids=[p.name for p in pieces.PIECES])
def test_every_backend_changes_alike(piece, monkeypatch, tmp_path):
    monkeypatch.setenv("EBVS_JIT", "0")
    monkeypatch.setenv("EBVS_KERNEL_CACHE", str(tmp_path))
    scenario, strategy, engines, *options = RUNS.get(piece.name, DEFAULT_RUN)
    _fresh_kernels()
    key = (scenario, strategy, engines, repr(options))
    if key not in _BASE:  # the unperturbed runs, once per run of RUNS
        _BASE[key] = _runs(scenario, strategy, engines, *options)
    base = _BASE[key]
    module = __import__(piece.module, fromlist=[piece.function])
    monkeypatch.setattr(module, piece.function, _perturbed(piece.name, piece.resolve()))
    # a cache of its own: the kept traces' key reads the sources, not what a monkeypatch replaced
    monkeypatch.setenv("EBVS_KERNEL_CACHE", str(tmp_path / "perturbed"))
    _fresh_kernels()
    try:
        new = _runs(scenario, strategy, engines, *options)
    finally:
        monkeypatch.undo()
        _fresh_kernels()
    for key, r in new.items():
        assert not np.allclose(_fingerprint(r), _fingerprint(base[key]), rtol=0, atol=1e-9), (
            f"{key} did not change when {piece.function} did: it has its own copy"
        )
    for e in engines:
        ref, comp = new[(e, "reference")], new[(e, "compiled")]
        assert _summary(ref) == _summary(comp), (e, _summary(ref), _summary(comp))
        assert np.allclose(_fingerprint(ref), _fingerprint(comp), rtol=0, atol=1e-6), e


def test_the_table_names_every_piece_once():
    names = [p.name for p in pieces.PIECES]
    assert len(names) == len(set(names))
    for p in pieces.PIECES:
        assert callable(p.resolve()), p
