"""The certified scan's step tests compiled into the RK45 step (:mod:`ebvs_hybrid.engines.codegen.scan_kernel`).

``step_tests`` decides a step from its ends: *settled* (no watched margin visits the other
side deeper than ``ε`` inside it) or *bracketed* (the flagged margins cross, and nothing
crosses deeper before). Held here against a dense sampling of the margins along real
steps' dense outputs (the arm's flow on paper-5.1, in ON and OFF_HOLD, the membership of
the start kept, so the margins run down to their crossings), and against
``GuardScan.first_crossing`` on the same step; and, on whole runs, the arc the verdicts
give against the arc of the scan deciding every step.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from helpers import random_starts
from scipy.integrate import solve_ivp

import ebvs_hybrid
from ebvs_hybrid.engines.codegen.flow_kernel import ContinuousSpec
from ebvs_hybrid.engines.codegen.scan_kernel import step_tests
from ebvs_hybrid.engines.continuous.driver import run_continuous
from ebvs_hybrid.engines.continuous.guard_scan import GuardScan, ScanPoint
from ebvs_hybrid.engines.continuous.ivp import WATCHED_EXTRAS
from ebvs_hybrid.engines.continuous.models import ReferenceModel
from ebvs_hybrid.hybrid.automaton import Automaton, Mode
from ebvs_hybrid.jit.ops import CasadiOps, is_const

EPS = 1e-6


def traced_tests(spec):
    """``step_tests`` as a CasADi function of its numeric inputs (one vector each)."""
    import casadi as ca

    n, N = spec.n, spec.npts
    sizes = dict(h=1, Q=4 * n, A_a=2 * N * n, A_b=2 * N * n, ev_a=2 * N + 6, ex_a=6, ev_b=2 * N + 6, ex_b=6)
    sizes.update(uv_a=2 * N, uv_b=2 * N, dir=2 * N + 6, par=5)
    syms = {k: ca.SX.sym(k, z) for k, z in sizes.items()}
    el = {k: [s[i] for i in range(s.numel())] for k, s in syms.items()}
    Q = [el["Q"][4 * i : 4 * i + 4] for i in range(n)]
    args = [el[k] for k in ("A_a", "A_b", "ev_a", "ex_a", "ev_b", "ex_b", "uv_a", "uv_b", "dir", "par")]
    out = step_tests(CasadiOps(), spec, syms["h"], Q, *args)
    f = ca.Function("tests", list(syms.values()), [ca.vertcat(*[ca.SX(x) if is_const(x) else x for x in out])])
    return lambda **kw: np.asarray(f(*[np.asarray(kw[k], dtype=float).ravel() for k in sizes])).ravel()


def margins_at(aut, member, uv) -> np.ndarray:
    """The watched margins (2N + 2) from the regions and the camera alone: ``g + h/2``
    inside, ``h/2 - g`` outside, ``‖s - s*‖∞ - tol``, the border margin."""
    g, hh = aut.regions.guards(uv), 0.5 * aut.scenario.hysteresis_px
    side = np.where(member, g + hh, hh - g).ravel()
    conv = -aut.convergence_margin(SimpleNamespace(uv=uv))
    return np.concatenate([side, [conv, float(np.min(aut.scenario.camera.border_margin(uv)))]])


def steps(sc, strategy, mode, t_end):
    """The steps of the arm's flow in ``mode`` from the start (solve_ivp, the scenario's step
    bound), each with the membership of its start: the region guards' signs there (a
    crossing inside a step flips its slot for the next one, as a jump would)."""
    aut = Automaton(sc, strategy)
    obs = aut.plant.observe(sc.q0)
    d = aut.initial_state(obs)
    d = aut.enter(aut.record_image(d, obs, aut.twist(d, 0.0, obs)), mode, 0.0, obs)
    model = ReferenceModel(aut)
    model.set_state(d)
    sol = solve_ivp(model.flow, (0.0, t_end), sc.q0, max_step=sc.step_bound, rtol=1e-8, atol=1e-10, dense_output=True)
    out = []
    for k, interp in enumerate(sol.sol.interpolants[1:], start=1):  # not the restart step (its mask is the driver's)
        member = aut.regions.membership(aut.plant.observe(sol.y[:, k]).uv)
        if np.any(margins_at(aut, member, aut.plant.observe(sol.y[:, k]).uv)[-2:] < 0):
            break  # converged or out of the image: the run would have ended
        out.append((member, sol.t[k], sol.y[:, k], sol.t[k + 1], sol.y[:, k + 1], interp))
    return aut, out


@pytest.mark.parametrize("strategy, mode", [("ibvs", Mode.ON), ("hold", Mode.OFF_HOLD)])
def test_the_verdicts_are_sound_on_the_arms_steps(paper51, strategy, mode):
    aut, arc = steps(paper51, strategy, mode, 0.8)
    tests = traced_tests(ContinuousSpec.from_automaton(aut))
    scan = GuardScan(aut, EPS)
    point = lambda t, y: ScanPoint(float(t), np.asarray(y, dtype=float), aut.plant.observe(y, t))
    R = 2 * paper51.s_star.shape[1] + 2
    seen = {"settled": 0, "bracketed": 0}
    for member, ta, ya, tb, yb, interp in arc:
        inside = member.ravel()
        shift = np.where(inside, 0.5, -0.5) * paper51.hysteresis_px
        dirs = np.concatenate([np.where(inside, -1.0, 1.0), [x for _, x in WATCHED_EXTRAS]])
        ends = []
        for t, y in ((ta, ya), (tb, yb)):
            obs = aut.plant.observe(y, t)
            J = paper51.robot.jacobc(y, paper51.eMc)
            extras = np.concatenate([[aut.convergence_margin(obs)], aut.fault_margins(y, obs, J)])
            A = paper51.camera.interaction_matrix(obs.uv, obs.Z) @ J
            ends.append((aut.regions.guards(obs.uv).ravel() + shift, extras, obs.uv.ravel(), A))
        (ga, exa, uva, Aa), (gb, exb, uvb, Ab) = ends
        verdict = tests(
            h=tb - ta, Q=interp.Q, A_a=Aa, A_b=Ab, ev_a=np.r_[ga, exa], ex_a=exa, ev_b=np.r_[gb, exb], ex_b=exb,
            uv_a=uva, uv_b=uvb, dir=dirs, par=[1e-8, 1e-10, EPS, 0.0, 0.5 * paper51.hysteresis_px],
        )  # fmt: skip
        settled, bracketed, cross = verdict[0] == 1, verdict[1] == 1, verdict[2 : 2 + R] == 1
        sampled = np.array([margins_at(aut, member, aut.plant.observe(interp(t)).uv) for t in np.linspace(ta, tb, 21)])
        hit = scan.first_crossing(
            SimpleNamespace(sol=SimpleNamespace(ts=np.array([ta, tb]), interpolants=[interp]), y=np.c_[ya, yb]),
            member, -1.0, point, point,
        )  # fmt: skip
        if settled:
            seen["settled"] += 1
            assert not bracketed and np.all(sampled >= -EPS) and hit is None
        if bracketed:
            seen["bracketed"] += 1
            assert cross.any() and np.all(sampled[-1, cross] < 0)
            assert np.all(sampled[:, ~cross] >= -EPS)  # the others are settled
            assert hit is not None and cross[hit.index]
    assert seen["settled"] >= 10 and seen["settled"] + seen["bracketed"] >= len(arc) - 3


@pytest.mark.parametrize("name, i", [("paper-5.1", k) for k in range(3)] + [("paper-5.2", k) for k in range(3)])
def test_the_kernels_scan_verdicts_are_the_scans(name, i, monkeypatch):
    """The fused step's verdicts on each step (settled; bracketed, with its crossing margins:
    ``scan_kernel``) give the very arc of ``GuardScan._scan_step`` deciding every step."""
    from ebvs_hybrid.engines.continuous import rk45 as continuous_rk

    sc = ebvs_hybrid.load_scenario(name) if i == 0 else random_starts(name, 3)[i]
    for st in ("ibvs", "hold", "predict"):
        fast = run_continuous(sc, st)
        monkeypatch.setattr(continuous_rk, "KERNEL_VERDICTS", False)
        slow = run_continuous(sc, st)
        monkeypatch.setattr(continuous_rk, "KERNEL_VERDICTS", True)
        assert fast.crossings == slow.crossings and fast.outcome == slow.outcome
        assert np.array_equal(fast.t, slow.t) and np.array_equal(fast.q, slow.q)
