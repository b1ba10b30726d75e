"""A blind-zone camera path planned to keep the predicted features in view (``predict-fov``).

The seed's path (eq. 7–9, :class:`~ebvs_hybrid.servo.prediction.FeaturePredictor`) is a straight
line between the start and end poses, and nothing stops it from carrying features towards
the border band (which ends the blind phase) or out of the image. Here the same end points
and the same timing ``α(τ) = 1 - exp(-τ/β)`` are kept, and the path is bent by a small
camera displacement ``δ(α) ∈ R⁶`` (a twist in the camera frame, zero at both ends):

    cMo(α) = exp(δ(α)) · cMo_line(α)

``δ`` is piecewise linear over ``K + 1`` waypoints ``α_k = k/K`` (the path is
:func:`~ebvs_hybrid.servo.fov_path.planned_path_pose`, the one definition the predictor, the
compiled kernels and the constraints below evaluate) and chosen by CasADi's ``Opti`` with IPOPT:

    minimise   Σ_k ‖W δ_k‖² + w_s Σ_k ‖δ_{k+1} - δ_k‖²
    subject to δ_0 = δ_K = 0,
               min(u, W_img - u, v, H_img - v)(feature i, waypoint k) ≥ band + m_k,
               Z(feature i, waypoint k) ≥ 0.05 m,

with the margin ``m_k`` ramping from 0 at the start (where a feature has just left the band)
to ``margin_px``. When the straight line already keeps the margin, ``δ = 0`` is the
optimum; when IPOPT finds no feasible path the straight line is kept (``planned = False``).
A Ctrl-C (or SIGTERM) during the solve, which IPOPT catches and reports as a failed solve, is
raised again once it returns (:func:`solve_interruptible`): the planner never swallows it.

Example
-------
>>> import numpy as np
>>> from ebvs_hybrid.scenario.definition import load_scenario
>>> from ebvs_hybrid.servo.vvs import estimate_pose
>>> sc = load_scenario("paper-5.2")
>>> cMo_e = estimate_pose(sc.camera, sc.P_o, sc.s_star).cMo
>>> p = FovPredictor(sc.camera, sc.P_o, cMo_e, cMo_e, 0.4, sc.regions)
>>> bool(np.allclose(p.features(1.0), sc.s_star))
True
"""

from __future__ import annotations

import contextlib
import io
import signal
import sys
import threading

import numpy as np

from ebvs_hybrid.jit.ops import NUMPY, CasadiOps
from ebvs_hybrid.model import camera as camera_model
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.servo import fov_path
from ebvs_hybrid.servo.prediction import FeaturePredictor

__all__ = ["FovPredictor", "solve_interruptible"]


def solve_interruptible(opti):
    """``opti.solve()``, with the exception a signal handler raised during it (Ctrl-C's
    KeyboardInterrupt, the CLI's SIGTERM) raised again after it. CasADi's IPOPT interface
    checks for signals in its callbacks, catches what the handler raises and stops the
    solve as failed (return status ``NonIpopt_Exception_Thrown``, a CasADi warning
    ``KeyboardInterruptException``), which a caller keeping a fallback for failed solves would
    swallow. CasADi's warnings (written to ``sys.stderr``) are held during the solve and
    passed on unless it was interrupted (the interrupted command says so in its one line).
    Outside the main thread (no handlers can be set) the solve is left as it is."""
    if threading.current_thread() is not threading.main_thread():
        return opti.solve()
    caught: list[BaseException] = []

    def relay(old):
        def handler(signum, frame):
            try:
                if callable(old):
                    old(signum, frame)
                elif old == signal.SIG_DFL:  # SIGTERM's default: terminate, as if unhandled
                    signal.signal(signum, signal.SIG_DFL)
                    signal.raise_signal(signum)
            except BaseException as exc:  # kept, raised again after the solve
                caught.append(exc)
                raise

        return handler

    sigs = (signal.SIGINT, signal.SIGTERM)
    olds = {s: signal.getsignal(s) for s in sigs}
    for s in sigs:
        if olds[s] not in (signal.SIG_IGN, None):
            signal.signal(s, relay(olds[s]))
    said = io.StringIO()
    try:
        with contextlib.redirect_stderr(said):
            return opti.solve()
    except RuntimeError:
        if caught:
            raise caught[0] from None
        raise
    finally:
        for s in sigs:
            if olds[s] is not None:
                signal.signal(s, olds[s])
        if not caught and said.getvalue():
            sys.stderr.write(said.getvalue())


class FovPredictor:
    """Predicted pose and features along a planned path that keeps ``margin_px`` between the
    predicted features and the border band; same interface as
    :class:`~ebvs_hybrid.servo.prediction.FeaturePredictor`."""

    def __init__(
        self,
        camera,
        P_o,
        cMo_start,
        cMo_end,
        beta,
        regions,
        margin_px: float = 15.0,
        waypoints: int = fov_path.WAYPOINTS,
    ):
        self.line = FeaturePredictor(camera, P_o, cMo_start, cMo_end, beta)
        self.camera, self.P_o, self.beta = camera, np.asarray(P_o, dtype=float), float(beta)
        self.regions, self.margin_px, self.K = regions, float(margin_px), int(waypoints)
        self.alphas = np.linspace(0.0, 1.0, self.K + 1)
        self.delta = np.zeros((self.K + 1, 6))
        self.planned = False
        self.straight_margin_px = self._path_margin()
        # the waypoints after the start (α_0 is where a feature has just left the band: margin
        # 0 asked, about 0 had, a test decided by rounding; the constraints skip it too)
        if np.any(self._waypoint_margins()[1:] < self._required()[1:]):
            self._plan()
        self.planned_margin_px = self._path_margin()

    # ------------------------------------------------------------------------- planning
    def _plan(self):
        import casadi as ca

        cam, K, ops = self.camera, self.K, CasadiOps()
        pp, P_o = self.line.params.tolist(), self.P_o.tolist()
        opti = ca.Opti()
        D = opti.variable(6, K + 1)
        opti.subject_to(D[:, 0] == 0)
        opti.subject_to(D[:, K] == 0)
        scale = ca.DM([1 / 0.05] * 3 + [1 / 0.1] * 3)  # 5 cm and 0.1 rad are "one unit"
        cost = 0
        lo = self.regions.band
        for k in range(K + 1):
            cost += ca.sumsqr(scale * D[:, k])
            if k < K:
                cost += 4.0 * ca.sumsqr(scale * (D[:, k + 1] - D[:, k]))
            if k in (0, K):
                continue
            m_k = self._required()[k]
            delta = [[D[c, i] for c in range(6)] for i in range(K + 1)]
            # the path's one definition at the waypoint (δ(α_k) = δ_k), projected by camera.project
            X, Y, Z = fov_path.planned_path_points(ops, pp, self.alpha(self._tau(self.alphas[k])), delta, P_o)
            for j in range(len(X)):
                u, v = camera_model.project(cam.xi, X[j], Y[j], Z[j])
                opti.subject_to(Z[j] >= 0.05)
                for expr in (u, cam.width - u, v, cam.height - v):
                    opti.subject_to(expr >= lo + m_k)
        opti.minimize(cost)
        opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "max_iter": 300})
        try:
            sol = solve_interruptible(opti)
        except RuntimeError:  # infeasible or not converged: keep the seed's straight line
            return
        self.delta = np.array(sol.value(D)).T
        self.planned = True

    def _tau(self, alpha: float) -> float:
        """The time after entry at which the path parameter reaches ``alpha``."""
        return -self.beta * np.log1p(-min(alpha, 1 - 1e-15))

    def _required(self) -> np.ndarray:
        """Margin asked of the features beyond the band at each waypoint (ramped from 0)."""
        return self.margin_px * np.minimum(1.0, 3.0 * np.arange(self.K + 1) / self.K)

    def _waypoint_margins(self) -> np.ndarray:
        """Distance beyond the band (px) of the worst feature at each waypoint."""
        return (
            np.array([np.min(self.camera.border_margin(self.features(self._tau(a)))) for a in self.alphas])
            - self.regions.band
        )

    def _path_margin(self, samples: int = 64) -> float:
        """Smallest distance (px) of any predicted feature to the image border along the path
        once it has left its start (``α ≥ 1/K``: at the start a feature has just left the band)."""
        alphas = np.linspace(self.alphas[1], 1.0, samples)
        return float(min(np.min(self.camera.border_margin(self.features(self._tau(a)))) for a in alphas))

    # ----------------------------------------------------------------- predictor interface
    def alpha(self, tau: float) -> float:
        return self.line.alpha(tau)

    @property
    def params(self) -> np.ndarray:
        """The straight line's 25 path parameters (the compiled kernels' ``pp``)."""
        return self.line.params

    def pose(self, tau: float) -> np.ndarray:
        """Predicted ``cMo`` at ``τ``: the straight-line pose bent by ``exp(δ(α))``
        (:func:`~ebvs_hybrid.servo.fov_path.planned_path_pose`)."""
        R, t = fov_path.planned_path_pose(NUMPY, self.line.params.tolist(), self.alpha(tau), self.delta.tolist())
        return sm.se3(np.array(R, dtype=float), np.array(t, dtype=float))

    def points(self, tau: float) -> np.ndarray:
        """Predicted camera-frame points ``(3, N)`` (:func:`~ebvs_hybrid.servo.fov_path.planned_path_points`)."""
        pp, delta = self.line.params.tolist(), self.delta.tolist()
        return np.array(fov_path.planned_path_points(NUMPY, pp, self.alpha(tau), delta, self.P_o.tolist()), float)

    def features(self, tau: float) -> np.ndarray:
        return self.camera.project(self.points(tau))
