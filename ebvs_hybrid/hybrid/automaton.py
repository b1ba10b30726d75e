"""The hybrid automaton of event-based visual servoing (seed §3–4; docs/design.md).

Discrete state ``d`` (:class:`DiscreteState`: the mode, the region membership, the jump
counter, the detector lock, the last image's features, joints, time and command, the held
twist, the predictor or odometry estimate, the smoothing offset and the entry times);
continuous state the joints ``q``. Defined once here and used by both engines: the
automaton knows what flows, what the guards are and what a jump does, not how time is
integrated.

- **Modes** (:mod:`ebvs_hybrid.hybrid.modes`). ``ON`` (IBVS on real images), ``OFF_HOLD`` (keep
  the last command), ``OFF_PREDICT`` (IBVS on predicted features), ``OFF_ODOMETRY`` (IBVS on
  features predicted from the joint readings). The strategy, a plug-in of
  :mod:`ebvs_hybrid.hybrid.strategies`, picks the OFF mode and its reset: ``ibvs`` has none (always
  ON), ``hold`` has ``OFF_HOLD`` (seed Fig. 2), ``predict`` and ``predict-fov`` have
  ``OFF_PREDICT`` (seed Fig. 5; the latter on a path planned to keep the features in view),
  ``odometry`` has ``OFF_ODOMETRY``.
- **Flows** (camera twist in the camera frame, then ``q̇ = cJ(q)⁺ v_c``):
  ON ``v = -k L̂⁺(s - s*)`` (eq. 1); OFF_HOLD ``v = v_last`` (``hold_frame = "camera"``) or
  ``v = cVw(q) v_hold``, the held flange twist of the base frame seen from the camera
  (``"base"``: the flange moves on a straight line); OFF_PREDICT
  ``v = -k L̂⁺(s_pred(τ) - s*)`` (eq. 6), ``τ = t - t_0`` with ``t_0`` the time of the last
  image (the path starts at its pose); OFF_ODOMETRY
  ``v = -k L̂⁺(pr(inv(wMe(q) eMc) ŵMo oP) - s*)`` with ``ŵMo`` estimated once by VVS at
  the last image (closed loop on the kinematics instead of open loop in time). Options:
  an adaptive gain ``k(‖e‖∞)`` and, at an OFF→ON switch, the term
  ``exp(-μ(t - t_s)) (v(t_s⁻) - v_ON(t_s))`` that removes the velocity jump (as ViSP's
  ``computeControlLaw(t)``). The controller sees the image through its own model
  (:mod:`ebvs_hybrid.servo.uncertainty`): noisy features, wrong intrinsics, depth and hand-eye.
- **Guards.** The region guards of :mod:`ebvs_hybrid.hybrid.regions`: every sign change is a
  *crossing* (a jump of the event generator, ``j ← j + 1``); a crossing that flips "some
  feature is in ON" is an *event*; the detector then picks the mode (ON iff some feature is
  in ON; the first iteration is always ON).
- **Dwell and hysteresis** (against chattering and Zeno, docs/engines.md). After every switch
  the detector is locked for ``min_dwell`` s (the crossings are still logged; the decision
  is taken when the lock ends); the first image starts such a lock, in ON, of
  ``scenario.first_lock`` s (the dwell; one frame period when the dwell is 0), so hybrid
  time does not depend on the frame period.
  With hysteresis ``h`` px a feature enters a region when its guard exceeds ``+h/2`` and
  leaves it when the guard falls below ``-h/2``.
- **Resets.** → OFF_HOLD: ``v_last`` is the last ON command; with ``hold_frame = "base"``
  ``v_hold = wVc(q_s) v_last`` (:func:`~ebvs_hybrid.model.geometry.flange_twist`). → OFF_PREDICT:
  ``cMo_s = VVS(p_s)`` on the last real features, ``cMo_e = VVS(s*)`` (once per run),
  ``τ = 0``. → OFF_ODOMETRY: ``ŵMo = wMe(q_s) eMc VVS(p_s)``. → ON: nothing (the next image
  gives the command), or the smoothing offset.

**The shape of a hybrid system** (HyEQ's ``(f, C, g, D)`` plus the terminal set; both
engines only schedule these): :meth:`Automaton.flow_map` ``f`` (``q̇`` of the mode),
:meth:`Automaton.in_flow_set` ``C``, :meth:`Automaton.jump_set` / :meth:`Automaton.in_jump_set`
``D``, :meth:`Automaton.jump_map` ``g`` (its resets :meth:`Automaton.enter`) and
:meth:`Automaton.terminal` (the one termination order, :mod:`ebvs_hybrid.hybrid.termination`).

Example
-------
>>> from ebvs_hybrid.scenario.definition import load_scenario
>>> sc = load_scenario("paper-5.2")
>>> aut = Automaton(sc, Strategy.PREDICT)
>>> aut.off_mode, aut.plugin.label
(<Mode.OFF_PREDICT: 'OFF_PREDICT'>, 'EBVS, prediction (seed Fig. 5)')

The hybrid system's data at paper-5.1's start, with ``hold``:

>>> sc = load_scenario("paper-5.1")
>>> aut = Automaton(sc, "hold")
>>> obs = aut.plant.observe(sc.q0)
>>> d = aut.initial_state(obs)
>>> aut.flow_map(d, 0.0, sc.q0, obs).shape  # f: the joint rates
(7,)
>>> member, due = aut.jump_set(d, 0.0, aut.regions.guards(obs.uv))  # D: nothing crossed yet
>>> due, aut.in_flow_set(d, 0.0, sc.q0), aut.terminal(sc.q0, obs) is None  # C, not terminal
(False, True, True)
>>> d = aut.record_image(d, obs, aut.twist(d, 0.0, obs))
>>> d2, crossings = aut.jump_map(d, 1.0, np.zeros_like(d.member))  # g: every feature out of ON
>>> d2.mode, len(crossings), d2.j
(<Mode.OFF_HOLD: 'OFF_HOLD'>, 1, 1)
>>> aut.terminal(sc.q_star, aut.plant.observe(sc.q_star))
<Outcome.CONVERGED: 'converged'>
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ebvs_hybrid.hybrid import jumps, termination
from ebvs_hybrid.hybrid.modes import Mode, Outcome, Strategy
from ebvs_hybrid.hybrid.regions import REGION_NAMES, Crossing, detect_on
from ebvs_hybrid.hybrid.strategies import plugin
from ebvs_hybrid.hybrid.termination import FAULTS, V_LOCAL_MIN
from ebvs_hybrid.jit.ops import NUMPY
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.servo import control, uncertainty
from ebvs_hybrid.servo.control import IBVSLaw
from ebvs_hybrid.servo.plant import Observation, Plant
from ebvs_hybrid.servo.prediction import FeaturePredictor
from ebvs_hybrid.servo.uncertainty import FrameNoise
from ebvs_hybrid.servo.vvs import estimate_pose

__all__ = ["Mode", "Strategy", "Outcome", "DiscreteState", "Automaton", "FAULTS", "V_LOCAL_MIN", "MODES", "is_zeno"]


# The modes in the order of their integer codes (ebvs_hybrid.hybrid.jumps.MODE_CODES).
MODES = (Mode.ON, Mode.OFF_HOLD, Mode.OFF_PREDICT, Mode.OFF_ODOMETRY)
assert tuple(m.value for m in MODES) == jumps.MODE_CODES

Z_MIN = 0.01  # m: a point closer than this to the camera plane is "behind the camera"
SIGMA_SINGULAR = 1e-3  # smallest singular value of cJ below which the arm is singular
RETREAT_FACTOR = 4.0  # mean depth beyond this × max(Z*, Z0) is a camera retreat


@dataclass(frozen=True)
class DiscreteState:
    mode: Mode
    member: np.ndarray  # (N, 2) booleans, [band, square]
    j: int = 0
    locked_until: float = 0.0  # the detector keeps the mode until then (dwell, first frame)
    v_last: np.ndarray | None = None  # last ON command (camera frame)
    v_hold: np.ndarray | None = None  # OFF_HOLD's held flange twist, base frame (hold_frame "base")
    last_uv: np.ndarray | None = None  # features of the last processed image (as measured)
    last_q: np.ndarray | None = None  # joint readings at the last processed image
    last_t: float = 0.0  # when the last image was taken
    predictor: FeaturePredictor | None = None
    wMo_est: np.ndarray | None = None  # odometry's target pose estimate
    v_offset: np.ndarray | None = None  # smoothing term at the last OFF→ON switch
    pred_t0: float = 0.0  # when the running prediction started (τ = t - pred_t0)
    t_entry: float = 0.0  # when the current mode was entered

    def replace(self, **kw) -> DiscreteState:
        return dataclasses.replace(self, **kw)


_GOAL_POSES: dict = {}


def _goal_pose(camera, P_o, s_star) -> np.ndarray:
    """``estimate_pose(camera, P_o, s_star).cMo``, remembered for the next automaton with the
    same model (a copy each time: callers may keep it)."""
    P_o, s_star = np.asarray(P_o, dtype=float), np.asarray(s_star, dtype=float)
    key = (estimate_pose, camera, P_o.shape, P_o.tobytes(), s_star.shape, s_star.tobytes())
    T = _GOAL_POSES.get(key)
    if T is None:
        T = estimate_pose(camera, P_o, s_star).cMo
        if len(_GOAL_POSES) >= 64:
            _GOAL_POSES.clear()
        _GOAL_POSES[key] = T
    return T.copy()


def is_zeno(jump_times: list[float], k: int, window: float) -> bool:
    """Accumulation test: the last ``k`` jumps all fell within ``window`` seconds."""
    return len(jump_times) >= k and jump_times[-1] - jump_times[-k] <= window


class Automaton:
    """Modes, flows, guards, resets and the event detector for one scenario and strategy."""

    def __init__(self, scenario, strategy: Strategy | str):
        self.scenario = scenario
        self.strategy = Strategy(strategy)
        self.plugin = plugin(self.strategy)
        self.plant = Plant.from_scenario(scenario)
        self.regions = scenario.regions
        unc = scenario.uncertainty
        # What the controller believes (equal to the truth unless the scenario says otherwise).
        self.camera_model = unc.camera_model(scenario.camera)
        self.eMc_model = unc.eMc_model(scenario.eMc)
        self.depth_scale = 1.0 + unc.depth_error
        self.noise = FrameNoise(unc.pixel_noise_px, unc.noise_seed, scenario.frame_period, scenario.s_star.shape[1])
        self.law = IBVSLaw(
            self.camera_model,
            scenario.s_star,
            np.full(scenario.s_star.shape[1], scenario.Z_star),
            scenario.gain,
            scenario.interaction,
            adaptive=scenario.gain_schedule,
        )
        self._cMo_end = None
        self.plans: list = []  # one record per planned blind-zone path (predict-fov)
        self.predictors: list = []  # the straight-path predictors of the run (their path diagnostics)
        self._z_retreat: float | None = None

    @property
    def z_retreat(self) -> float:
        """The retreat depth of the scenario's start (computed on first use)."""
        if self._z_retreat is None:
            self._z_retreat = float(self.retreat_depth(self.plant.observe(self.scenario.q0).Z))
        return self._z_retreat

    def set_start(self, q0) -> None:
        """The run starts at ``q0`` (not the scenario's start): its retreat depth is that of
        its own first image, as for each run of the sampled engine."""
        self._z_retreat = float(self.retreat_depth(self.plant.observe(np.asarray(q0, dtype=float)).Z))

    def retreat_depth(self, Z0: np.ndarray):
        """The mean depth beyond which the camera has retreated, from the depths ``Z0`` of
        the first image (``(N,)``, or ``(N, m)`` for ``m`` runs)."""
        return RETREAT_FACTOR * np.maximum(self.scenario.Z_star, np.max(Z0, axis=0))

    @property
    def off_mode(self) -> Mode | None:
        return self.plugin.off_mode

    # ------------------------------------------------------------------ state and flows
    def initial_state(self, obs: Observation) -> DiscreteState:
        return DiscreteState(
            mode=Mode.ON,
            member=self.regions.membership(obs.uv),
            locked_until=self.plugin.detector_lock(self.scenario),
        )

    def measure(self, obs: Observation) -> np.ndarray:
        """The features the controller extracts from the image at ``obs.t`` (with the
        scenario's pixel noise, one draw per frame)."""
        return uncertainty.measured_features(NUMPY, obs.uv, self.noise(obs.t) if self.noise.sigma else None)

    def measured_view(self, obs: Observation):
        """The real image as the controller sees it: measured features and estimated depths."""
        return self.measure(obs), uncertainty.depth_estimate(NUMPY, obs.Z, self.depth_scale)

    def on_twist(self, obs: Observation) -> np.ndarray:
        """The IBVS command from the real image (eq. 1)."""
        return self.law.twist(*self.measured_view(obs))

    def controller_view(self, d: DiscreteState, t: float, obs: Observation):
        """The features ``s`` (2, N) and depths ``Z`` (N,) the law works on in mode
        ``d.mode``: measured in ON, else the strategy's (predicted in OFF_PREDICT and
        OFF_ODOMETRY; ``None`` in OFF_HOLD: no law runs)."""
        if d.mode is Mode.ON:
            return self.measured_view(obs)
        return self.plugin.view(self, d, t, obs)

    def command(self, d: DiscreteState, t: float, obs: Observation):
        """``(v_c, s)``: the flow's commanded camera twist (camera frame) and the features it
        was computed from (NaN in OFF_HOLD)."""
        view = self.controller_view(d, t, obs)
        if view is None:
            return self.held_twist(d, obs), np.full(self.scenario.s_star.shape, np.nan)
        v = self.law.twist(*view)
        if d.mode is Mode.ON and d.v_offset is not None:
            v = control.smoothed_twist(NUMPY, self.scenario.smooth_mu, t - d.t_entry, v, d.v_offset)
        return v, view[0]

    def held_twist(self, d: DiscreteState, obs: Observation) -> np.ndarray:
        """OFF_HOLD's camera twist (camera frame) at the joints ``obs.q``: the last ON command
        itself (``hold_frame = "camera"``), or the camera twist of the held base-frame flange
        twist, ``v_c = cVw(q) v_hold`` (``"base"``, :func:`~ebvs_hybrid.model.geometry.camera_twist`
        with the controller's hand-eye model)."""
        if d.v_hold is None:
            assert d.v_last is not None  # OFF_HOLD is entered from ON, which sets it
            return d.v_last
        cRw = self.plant.cMw(obs.q, self.eMc_model)[:3, :3].tolist()
        c_pe = sm.inv(self.eMc_model)[:3, 3].tolist()
        return np.array(sm.held_twist(cRw, c_pe, np.asarray(d.v_hold, dtype=float).tolist()), dtype=float)

    def twist(self, d: DiscreteState, t: float, obs: Observation) -> np.ndarray:
        """The flow's commanded camera twist ``v_c`` (camera frame) in mode ``d.mode``."""
        return self.command(d, t, obs)[0]

    def record_image(self, d: DiscreteState, obs: Observation, v_c: np.ndarray) -> DiscreteState:
        """An image was processed in ON: remember its features (as measured), the joint
        readings and the command it gave."""
        q = None if obs.q is None else np.array(obs.q, dtype=float)
        return d.replace(last_uv=self.measure(obs).copy(), last_q=q, last_t=obs.t, v_last=np.array(v_c, dtype=float))

    def error_inf(self, uv: np.ndarray) -> float:
        """``‖s - s*‖∞`` in pixels."""
        return float(np.max(np.abs(uv - self.scenario.s_star)))

    def convergence_margin(self, obs: Observation) -> float:
        """Positive once ``‖s - s*‖∞`` is below the tolerance."""
        return self.scenario.tolerance_px - self.error_inf(obs.uv)

    def fault_margins(
        self, q: np.ndarray, obs: Observation, J: np.ndarray | None = None, z_retreat: float | None = None
    ) -> np.ndarray:
        """Signed margins in :data:`FAULTS` order; a negative one ends the run. ``J``: the
        camera Jacobian ``cJ(q)`` (true hand-eye) when the caller has it already;
        ``z_retreat``: the run's retreat depth (default that of the scenario's start)."""
        z_retreat = self.z_retreat if z_retreat is None else z_retreat
        if J is None:
            J = self.scenario.robot.jacobc(q, self.scenario.eMc)
        with np.errstate(invalid="ignore"):
            return np.array(
                [
                    float(np.min(obs.Z)) - Z_MIN,
                    float(np.min(self.scenario.camera.border_margin(obs.uv))),
                    self.scenario.robot.limit_margin(q),
                    float(np.linalg.svd(J, compute_uv=False)[-1]) - SIGMA_SINGULAR,
                    z_retreat - float(np.mean(obs.Z)),
                ]
            )

    # ------------------------------------------------------------------------- jumps
    def target_mode(self, member: np.ndarray, first: bool = False) -> Mode:
        """The event detector's decision."""
        if self.off_mode is None or detect_on(member, first):
            return Mode.ON
        return self.off_mode

    def update_membership(self, member: np.ndarray, guards: np.ndarray, dead_zone_px: float = 0.0) -> np.ndarray:
        """Membership after a guard sample, with the scenario's hysteresis (a Schmitt trigger
        of width ``h``: in above ``+h/2``, out below ``-h/2``) and, for the sampled engine's
        frames, a dead zone (``dead_zone_px = jumps.DEAD_ZONE_PX``: thresholds
        ``±max(h/2, 1e-9)``, so that float noise on a boundary cannot decide a crossing):
        :func:`ebvs_hybrid.hybrid.jumps.update_membership`."""
        return jumps.update_membership(member, guards, self.scenario.hysteresis_px, dead_zone_px)

    @staticmethod
    def locked(d: DiscreteState, t: float) -> bool:
        """The detector is locked (first frame, or a dwell after a switch)."""
        return bool(jumps.locked(t, d.locked_until))

    # ------------------------------------------- the hybrid system (f, C, g, D) and its terminal set
    def flow_map(self, d: DiscreteState, t: float, q: np.ndarray, obs: Observation | None = None) -> np.ndarray:
        """HyEQ's flow map ``f``: ``q̇ = cJ(q)⁺ v_c``, ``v_c`` the twist of mode ``d.mode``
        (:meth:`twist`; ``obs``: ``Plant.observe(q, t)`` when the caller has it)."""
        obs = self.plant.observe(q, t) if obs is None else obs
        return self.plant.joint_rates(q, self.twist(d, t, obs))

    def in_flow_set(self, d: DiscreteState, t: float, q: np.ndarray, obs: Observation | None = None) -> bool:
        """HyEQ's flow set ``C``: the state flows on, neither in the jump set (no crossing
        due, no free detector wanting another mode) nor terminal."""
        obs = self.plant.observe(q, t) if obs is None else obs
        member = self.update_membership(d.member, self.regions.guards(obs.uv))
        return not self.in_jump_set(d, t, member) and self.terminal(q, obs) is None

    def jump_set(self, d: DiscreteState, t: float, guards: np.ndarray, dead_zone_px: float = 0.0):
        """HyEQ's jump set ``D`` at a guard sample ``guards`` ``(N, 2)``: ``(member, due)``,
        the membership after the sample (:meth:`update_membership`) and whether a jump is due."""
        member = self.update_membership(d.member, guards, dead_zone_px)
        return member, self.in_jump_set(d, t, member)

    def in_jump_set(self, d: DiscreteState, t: float, member: np.ndarray) -> bool:
        """A jump is due at ``t``: some membership changed, or the detector is free and
        wants another mode (the end of a lock)."""
        return bool(np.any(member != d.member)) or (not self.locked(d, t) and self.target_mode(member) is not d.mode)

    def terminal(
        self,
        q: np.ndarray,
        obs: Observation,
        *,
        t: float = -np.inf,
        v: np.ndarray | None = None,
        vvs_failed: bool = False,
        zeno: bool = False,
        J: np.ndarray | None = None,
    ):
        """The terminal set: the outcome of the run at ``(t, q)`` (``obs`` its observation;
        ``v`` the twist, read at ``t ≥ t_max``; the verdicts of a jump taken there), or None,
        in the one order of :mod:`~ebvs_hybrid.hybrid.termination`."""
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(obs.P_c))):
            return termination.terminal(finite=False)  # no margin of a non-finite state is read
        return termination.terminal(
            self.fault_margins(q, obs, J),
            self.convergence_margin(obs),
            vvs_failed=vvs_failed,
            zeno=zeno,
            t=t,
            t_max=self.scenario.t_max,
            v_norm=np.inf if v is None else float(np.linalg.norm(v)),
        )

    def diagnostics(self) -> dict:
        """What the run's predictors reported: the largest distance (mm) of a predicted
        (virtual) camera centre from the chord start → goal (``predicted_path_deviation_mm``:
        0 for ``prediction.path = "camera-line"``); for ``predict-fov``, the smallest
        distance of the predicted features to the border on the straight path and on the
        planned one."""
        out = {}
        if self.predictors:
            out["predicted_path_deviation_mm"] = max(p.chord_deviation_mm() for p in self.predictors)
        if not self.plans:
            return out
        return {
            **out,
            "fov_plans": self.plans,
            "fov_margin_gain_px": float(
                min(p["planned_margin_px"] for p in self.plans) - min(p["straight_margin_px"] for p in self.plans)
            ),
        }

    def cMo_end(self):
        """The goal pose, VVS on ``s*`` (computed once per camera model, target and ``s*``)."""
        if self._cMo_end is None:
            self._cMo_end = _goal_pose(self.camera_model, self.scenario.P_o, self.scenario.s_star)
        return self._cMo_end

    def straight_predictor(self, cMo_start):
        """The seed's predictor from ``cMo_start`` to the goal (``prediction.path``)."""
        sc = self.scenario
        pred = FeaturePredictor(self.camera_model, sc.P_o, cMo_start, self.cMo_end(), sc.beta_s, sc.prediction_path)
        self.predictors.append(pred)
        return pred

    def enter(self, d: DiscreteState, mode: Mode, t: float, obs: Observation | None = None) -> DiscreteState:
        """The reset map of a switch into ``mode`` at time ``t`` (``obs``: the state there,
        needed only by the smoothing option)."""
        if mode is d.mode:
            return d
        if mode is Mode.ON:
            offset = None
            if self.scenario.smooth_mu > 0 and obs is not None and d.mode is not Mode.ON:
                offset = self.twist(d, t, obs) - self.on_twist(obs)
            return d.replace(mode=mode, t_entry=t, v_offset=offset)
        # An ON visit of zero length (only possible with no minimum dwell) processed no
        # image: the OFF mode resumes as if it had not happened (same held command, same
        # running prediction).
        resumed = bool(jumps.resumed(MODES.index(d.mode), t, d.t_entry, d.j))
        if mode is not self.off_mode:
            raise ValueError(f"strategy {self.strategy.value} has no mode {mode.value}")
        return self.plugin.enter(self, d, t, resumed)

    def jump_map(self, d: DiscreteState, t: float, member: np.ndarray, obs: Observation | None = None):
        """HyEQ's jump map ``g``: apply a change of membership (and/or the end of a detector
        lock) at time ``t``; the reset of a switch is :meth:`enter`.

        Returns ``(d_new, logged)`` with the crossings in fixed priority order (feature,
        then region), ``j`` advanced by one per crossing, and each crossing's ``event`` flag
        set when it flipped "some feature is in ON" (the rules of :mod:`ebvs_hybrid.hybrid.jumps`).
        """
        off = self.off_mode
        plan = jumps.plan_jumps(
            d.member.reshape(-1, 1),
            member.reshape(-1, 1),
            [d.j],
            [MODES.index(d.mode)],
            [self.locked(d, t)],
            None if off is None else MODES.index(off),
        )
        logged = [
            Crossing(t, jj, slot // 2 + 1, REGION_NAMES[slot % 2], "in" if into else "out", event=ev)
            for slot, jj, into, ev in zip(*(a.tolist() for a in (plan.slots, plan.cross_j, plan.into, plan.event)))
        ]
        if not plan.switched[0]:
            return d.replace(member=member.copy(), j=int(plan.j[0])), logged
        d = d.replace(member=member.copy(), j=int(plan.j[0]), locked_until=t + self.scenario.dwell)  # the dwell lock
        return self.enter(d, MODES[plan.mode[0]], t, obs), logged

    jump = jump_map  # the name the tests and plug-ins know
