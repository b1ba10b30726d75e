"""What the frame kernel and the flow kernel compute alike, written once for both: the glue
between a kernel's spec and the pieces of the one model (docs/design.md, *One model*).

The maths is the pieces' (:mod:`ebvs_hybrid.hybrid.pieces`), looked up through their modules
at trace time; here is only how a kernel feeds them from its spec (``KernelSpec`` or
``ContinuousSpec``, which share these fields): the points of a pose, their pixels, the law on
the controller's features, the controller's own chain under a hand-eye error and the rates.

>>> transform([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], [0.0, 0.0, 0.5], ((0.1,), (0.0,), (0.0,)))
([0.1], [0.0], [0.5])
"""

from __future__ import annotations

import numpy as np

from ebvs_hybrid.jit.ops import add, dot
from ebvs_hybrid.model import actuator, camera, robot
from ebvs_hybrid.servo import control

__all__ = [
    "scenario_constants",
    "hand_eye_model",
    "actuator_fields",
    "transform",
    "project",
    "interaction",
    "law",
    "controller_chain",
    "rates",
    "actuate",
]


def _rows(x) -> tuple:
    return tuple(map(tuple, np.asarray(x, dtype=float).tolist()))


def _intrinsics(cam) -> tuple:
    return (float(cam.fx), float(cam.fy), float(cam.cx), float(cam.cy), float(cam.width), float(cam.height))


def scenario_constants(sc, law=None) -> dict:
    """The constants of the scenario ``sc`` that both kernels fold in, extracted once for the
    frame kernel's ``KernelSpec`` and the flow kernel's ``ContinuousSpec`` (the fields they
    share, as Python floats): the robot's link table and joint limits, the camera chain, the
    target points, the camera, the goal and regions, the law (gain, ``L̂`` choice, ``L*`` and
    its pseudo-inverse from ``law``, default the scenario's, an adaptive gain, the switch
    smoothing), the controller's beliefs (intrinsics, depth scale, hand-eye, pixel noise) and
    the actuators (:func:`actuator_fields`).

    >>> from ebvs_hybrid.scenario.definition import load_scenario
    >>> c = scenario_constants(load_scenario("paper-5.1"))
    >>> c["cam"][:2], c["path"], c["noise"]
    ((550.0, 550.0), 'seed', False)
    """
    from ebvs_hybrid.hybrid.automaton import Z_MIN
    from ebvs_hybrid.model import geometry as sm

    cam, unc = sc.camera, sc.uncertainty
    cam_m = unc.camera_model(cam)
    if law is None:
        law = control.IBVSLaw(cam_m, sc.s_star, np.full(sc.s_star.shape[1], sc.Z_star), sc.gain, sc.interaction)
    L_star, L_star_pinv = law.desired_interaction
    cMe = sm.inv(sc.eMc)
    return dict(
        links=robot.link_table(sc.robot.dh),
        cMe=(_rows(cMe[:3, :3]), tuple(cMe[:3, 3].tolist())),
        P_w=_rows(sm.transform_points(sc.wMo, sc.P_o)),
        P_o=_rows(sc.P_o),
        cam=_intrinsics(cam),
        s_star=_rows(sc.s_star),
        band=float(sc.regions.band),
        half_square=float(sc.regions.square) / 2,
        qlim=_rows(sc.robot.qlim),
        gain=float(sc.gain),
        tolerance=float(sc.tolerance_px),
        interaction=str(getattr(sc.interaction, "value", sc.interaction)),
        L_star=_rows(L_star),
        L_star_pinv=_rows(L_star_pinv),
        z_min=float(Z_MIN),
        path=str(getattr(sc.prediction_path, "value", sc.prediction_path)),
        adaptive=None if sc.gain_schedule is None else sc.gain_schedule.constants,
        smooth_mu=float(sc.smooth_mu),
        cam_model=None if cam_m is cam else _intrinsics(cam_m),
        depth_scale=1.0 + float(unc.depth_error),
        cMe_model=hand_eye_model(sc),
        noise=bool(unc.pixel_noise_px),
        **actuator_fields(sc),
    )


def hand_eye_model(sc) -> tuple | None:
    """``(R rows, p)`` of ``inv(eMc_model)`` when the controller's hand-eye differs from the
    truth (:meth:`~ebvs_hybrid.servo.uncertainty.Uncertainty.eMc_model`), else None."""
    from ebvs_hybrid.model import geometry as sm

    unc = sc.uncertainty
    if not (any(unc.emc_translation_error_m) or any(unc.emc_rpy_error_deg)):
        return None
    cMe = sm.inv(unc.eMc_model(sc.eMc))
    return (tuple(map(tuple, cMe[:3, :3].tolist())), tuple(cMe[:3, 3].tolist()))


def actuator_fields(sc) -> dict:
    """The spec fields of the arm's actuators: ``qd_max`` the robot's speed limits (rad/s, for
    the command's rate ratio; None without them) and ``saturation`` the scenario's rule when
    its limits are on (``"scale"``/``"clip"``), else None (:mod:`~ebvs_hybrid.model.actuator`)."""
    qd_max = None if sc.robot.qd_max is None else tuple(sc.robot.qd_max.tolist())
    return {"qd_max": qd_max, "saturation": sc.saturation.value if sc.limits else None}


def transform(R, t, P):
    """``R P_j + t`` for the columns of the constant points ``P`` (3 rows): lists X, Y, Z."""
    cols = [[P[0][j], P[1][j], P[2][j]] for j in range(len(P[0]))]
    return tuple([add(dot(R[r], Pj), t[r]) for Pj in cols] for r in range(3))


def project(cam, X, Y, Z):
    """The pixels ``u, v`` (lists) of the points (:func:`~ebvs_hybrid.model.camera.project`)."""
    uv = [camera.project(cam, X[j], Y[j], Z[j]) for j in range(len(X))]
    return [p[0] for p in uv], [p[1] for p in uv]


def interaction(cam, u, v, Z):
    """Rows ``[Lu_1, Lv_1, ...]`` of ``L(s, Z)`` in pixels for the intrinsics ``cam``
    (:func:`~ebvs_hybrid.model.camera.interaction_rows`)."""
    rows = []
    for j in range(len(u)):
        rows.extend(camera.interaction_rows(cam, u[j], v[j], Z[j]))
    return rows


def law(ops, spec, u, v, Z):
    """``(v_c, certified)`` of ``-k L̂⁺ (s - s*)`` on the features ``u, v`` at depths ``Z``, with
    the controller's intrinsics and gain (:func:`~ebvs_hybrid.servo.control.ibvs_twist`)."""
    e = []
    for j in range(len(u)):
        e += [u[j] - spec.s_star[0][j], v[j] - spec.s_star[1][j]]
    L = None if spec.interaction == "desired" else interaction(spec.ctl_cam, u, v, Z)
    k = control.law_gain(ops, spec.gain, spec.adaptive, e)
    return control.ibvs_twist(ops, spec.interaction, L, e, k, spec.L_star, spec.L_star_pinv)


def controller_chain(ops, spec, q, R, cols):
    """``(cRw, ᶜp_e, cJ columns)`` with the controller's hand-eye (the held twist's and the
    rate controller's): the true chain's own without a hand-eye error."""
    if spec.cMe_model is None:
        return R, spec.cMe[1], cols
    Rm, _, cols_m = robot.camera_chain(ops, spec.links, spec.cMe_model, q)
    return Rm, spec.cMe_model[1], cols_m


def rates(ops, spec, cols, cols_m, vel, refine):
    """``(q̇, cert_j)``: the rates of the controller's Jacobian; with a hand-eye error the
    certificate also covers the true one (σ_min ≥ 0.02 there: the singularity margin > 0)."""
    qd, cert_j = robot.rates(ops, cols_m, vel, refine=refine)
    if spec.cMe_model is not None:
        _, cert_true = robot.rates(ops, cols, [0.0] * 6, refine=False)  # its pivots only (v = 0 folds away)
        cert_j = ops.and_(cert_j, cert_true)
    return qd, cert_j


def actuate(ops, spec, qd):
    """``(q̇, r)``: the rates the arm performs for the command ``qd`` (saturated at the
    robot's ``qd_max`` when the scenario's limits are on, :func:`~ebvs_hybrid.model.actuator.saturate`)
    and the command's rate ratio ``r`` (:func:`~ebvs_hybrid.model.actuator.rate_ratio`; NaN
    for a robot without limits)."""
    if spec.qd_max is None:
        return list(qd), float("nan")
    ratio = actuator.rate_ratio(ops, qd, spec.qd_max)
    if spec.saturation is None:
        return list(qd), ratio
    return actuator.saturate(ops, qd, spec.qd_max, actuator.Saturation(spec.saturation)), ratio
