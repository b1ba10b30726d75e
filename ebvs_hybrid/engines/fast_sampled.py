"""The sampled engine's fast frame loop (the default of :func:`~ebvs_hybrid.engines.sampled.run_sampled`).

Same model and same decisions as the reference loop
(:func:`~ebvs_hybrid.engines.sampled.run_sampled_reference`), in the same order each frame
(non-finite state, jump, faults, twist, record, convergence, timeout, step). The numbers of a
frame come from one call of the compiled kernel (:mod:`ebvs_hybrid.engines.kernels`); the
discrete part stays with the :class:`~ebvs_hybrid.automaton.Automaton`: every jump is
``aut.jump`` (resets, VVS, dwell), run only on the frames where the membership changes or a
detector lock ends. A frame the kernel cannot certify is finished with the reference
functions applied to the kernel's values:

- a non-finite pixel: the guards, the margins and the convergence test of the automaton
  (NaN-propagating, as the reference);
- ``σ_min(cJ) < 0.02`` (no certificate): the SVD of the kernel's ``cJ`` for the
  singularity margin of ``Automaton.fault_margins`` and ``robot.dls_inverse`` (damped least
  squares) for the joint rates;
- ``L̂ᵀL̂`` not positive definite: ``Automaton.command`` (``np.linalg.pinv``).

Scenarios and strategies the kernel does not cover (:func:`~ebvs_hybrid.engines.kernels.supports`)
run on the reference loop.
"""

from __future__ import annotations

import numpy as np

from ..automaton import FAULTS, V_LOCAL_MIN, Automaton, Mode, Outcome, is_zeno
from ..errors import VVSError
from ..plant import Observation
from ..prediction import FeaturePredictor
from ..results import SimulationResult
from .kernels import KernelSpec, alpha, casadi_kernel, dls_rates, predictor_params, singular_margin

__all__ = ["run_sampled_fast", "MODES", "LOCK_EPS"]

MODES = (Mode.ON, Mode.OFF_HOLD, Mode.OFF_PREDICT)
LOCK_EPS = 1e-12  # Automaton.locked: t < locked_until (1 - 1e-12)
_FAST_FAULTS = (0, 1, 2, 4)  # kernel margins in FAULTS order (3, the singularity, is certified)


def kernel_observation(kern_uv, kern_Pc, q, t) -> Observation:
    """An :class:`Observation` from kernel values (``cMo`` is not computed by the kernel)."""
    N = kern_uv.size // 2
    return Observation(cMo=None, P_c=np.array(kern_Pc, dtype=float).reshape(3, N), uv=np.array(kern_uv, dtype=float).reshape(2, N),
                       q=np.array(q, dtype=float), t=float(t))


def run_sampled_fast(scenario, strategy, q0=None) -> SimulationResult | None:
    """Run one scenario on the fast loop; None when CasADi is missing (the caller then runs
    the reference loop)."""
    aut = Automaton(scenario, strategy)
    sc = scenario
    spec = KernelSpec.from_scenario(sc, aut.law)
    kern = casadi_kernel(spec)
    if kern is None:
        return None
    T = sc.frame_period
    N = spec.npts
    off_mode = aut.off_mode
    k_max = int(np.ceil(sc.t_max / T))
    K = k_max + 2
    Qr, UVr, Vr, SCr = np.empty((K, spec.n)), np.empty((K, 2 * N)), np.empty((K, 6)), np.empty((K, 2 * N))
    PCr = np.empty((K, 3 * N))
    Jr, Mr = np.empty(K, dtype=int), np.empty(K, dtype=np.int8)
    nan8 = np.full(2 * N, np.nan)
    q = kern.q
    q[:] = np.asarray(sc.q0 if q0 is None else q0, dtype=float)
    kern.sel[:] = 0.0
    kern.zr[0] = aut.z_retreat
    kern.mem[:] = 0.0
    kern.ev()
    d = aut.initial_state(kernel_observation(kern.uv, kern.Pc, q, 0.0))
    kern.mem[:] = d.member.ravel()
    kern.ev()
    logged_all, jump_times = [], []
    images = 0
    outcome = None
    last_on = None  # the frame of the last processed image, not yet given to record_image
    beta = sc.beta_s
    mode = d.mode
    pred = False
    lock_thr = d.locked_until * (1 - LOCK_EPS)
    tol = sc.tolerance_px
    k = 0
    n_rec = 0
    while True:
        t = k * T
        if k > 0:
            if pred:
                kern.alpha[0] = alpha(t - d.pred_t0, beta)
            kern.ev()
        fin_qp, fin_uv, changed, any_on, cert_j, cert_l, m_z, m_b, m_l, m_r, err = kern.flags.tolist()
        if not fin_qp:
            outcome = Outcome.NON_FINITE
            break
        obs_k = None
        if k > 0:
            if fin_uv:
                need = bool(changed)
                if not need and t >= lock_thr:
                    target = Mode.ON if off_mode is None or any_on else off_mode
                    need = target is not mode
                member = kern.mem_out.reshape(N, 2) > 0.5 if need else None
            else:
                obs_k = kernel_observation(kern.uv, kern.Pc, q, t)
                member = aut.update_membership(d.member, aut.regions.guards(obs_k.uv))
                need = aut.needs_jump(d, t, member)
            if need:
                if last_on is not None:
                    d = aut.record_image(d, kernel_observation(UVr[last_on], PCr[last_on], Qr[last_on], last_on * T), Vr[last_on])
                    last_on = None
                if obs_k is None:
                    obs_k = kernel_observation(kern.uv, kern.Pc, q, t)
                j_before = d.j
                try:
                    d, logged = aut.jump(d, t, member, obs_k)
                except VVSError:
                    outcome = Outcome.VVS_FAILURE
                    break
                logged_all.extend(logged)
                jump_times.extend([t] * (d.j - j_before))
                kern.mem[:] = d.member.ravel()
                lock_thr = d.locked_until * (1 - LOCK_EPS)
                if d.mode is not mode:
                    mode = d.mode
                    pred = mode is Mode.OFF_PREDICT
                    kern.sel[0] = 1.0 if mode is Mode.OFF_HOLD else 0.0
                    kern.sel[1] = 1.0 if pred else 0.0
                    if mode is Mode.OFF_HOLD:
                        kern.vh[:] = d.v_last
                    if pred:
                        if type(d.predictor) is not FeaturePredictor:
                            raise RuntimeError("fast sampled engine: unexpected predictor type")
                        kern.pp[:] = predictor_params(d.predictor)
                        beta = d.predictor.beta
                        kern.alpha[0] = alpha(t - d.pred_t0, beta)
                    kern.ev()
                    fin_qp, fin_uv, changed, any_on, cert_j, cert_l, m_z, m_b, m_l, m_r, err = kern.flags.tolist()
                if is_zeno(jump_times, sc.zeno_jumps, sc.zeno_window):
                    outcome = Outcome.ZENO
                    break
        # faults
        if fin_uv and cert_j:
            margins = (m_z, m_b, m_l, 1.0, m_r)
            if m_z < 0 or m_b < 0 or m_l < 0 or m_r < 0:
                outcome = FAULTS[next(i for i in _FAST_FAULTS if margins[i] < 0)]
                break
        else:
            if fin_uv:  # no certificate: the exact σ_min
                margins = np.array([m_z, m_b, m_l, singular_margin(kern.J, spec.n), m_r])
            else:
                if obs_k is None:
                    obs_k = kernel_observation(kern.uv, kern.Pc, q, t)
                margins = aut.fault_margins(q, obs_k)
            if np.any(margins < 0):
                outcome = FAULTS[int(np.argmax(margins < 0))]
                break
        # the flow's twist and the step
        hold = mode is Mode.OFF_HOLD
        if fin_uv and (hold or cert_l):
            v = kern.v
            s_ctrl = nan8 if hold else kern.s_ctrl
            qn = kern.qn if cert_j else None
        else:
            if obs_k is None:
                obs_k = kernel_observation(kern.uv, kern.Pc, q, t)
            if last_on is not None:
                d = aut.record_image(d, kernel_observation(UVr[last_on], PCr[last_on], Qr[last_on], last_on * T), Vr[last_on])
                last_on = None
            v, s_c = aut.command(d, t, obs_k)
            v = np.asarray(v, dtype=float)
            s_ctrl = np.asarray(s_c, dtype=float).reshape(-1)
            qn = None
        Qr[k] = q
        UVr[k] = kern.uv
        PCr[k] = kern.Pc
        Vr[k] = v
        SCr[k] = s_ctrl
        Jr[k] = d.j
        Mr[k] = 0 if mode is Mode.ON else (1 if hold else 2)
        n_rec = k + 1
        if mode is Mode.ON:
            images += 1
            last_on = k
        if (tol - err > 0) if fin_uv else (aut.convergence_margin(obs_k) > 0):
            outcome = Outcome.CONVERGED
            break
        if k >= k_max:
            outcome = Outcome.LOCAL_MINIMUM if np.linalg.norm(v) < V_LOCAL_MIN else Outcome.TIMEOUT
            break
        if qn is None:
            qn = q + T * dls_rates(kern.J, spec.n, v)
        q[:] = qn
        k += 1
    if outcome is not Outcome.CONVERGED and n_rec != k + 1:
        # The run ended before the sample at t_k was recorded: keep the state it ended in.
        Qr[n_rec], UVr[n_rec], Vr[n_rec], SCr[n_rec] = q, kern.uv, np.nan, np.nan
        Jr[n_rec] = d.j
        Mr[n_rec] = MODES.index(d.mode)
        n_rec += 1
    names = [m.value for m in MODES]
    return SimulationResult.of_run(
        aut, "sampled", crossings=logged_all, outcome=outcome, t_final=k * T, images_processed=images, frames=k + 1,
        t=np.arange(n_rec) * T, j=Jr[:n_rec].copy(), q=Qr[:n_rec].copy(), features=UVr[:n_rec].reshape(n_rec, 2, N),
        twist=Vr[:n_rec].copy(), mode=np.array([names[c] for c in Mr[:n_rec]]),
        controller_features=SCr[:n_rec].reshape(n_rec, 2, N),
    )
