"""The discrete state of the runs the sampled engine drives, and their jumps.

:class:`RunStates` is :class:`~ebvs_hybrid.hybrid.automaton.DiscreteState` for ``A`` runs at once,
as arrays with one column per active run: the backends' inputs in the compiled kernel's layout
(:func:`~ebvs_hybrid.engines.codegen.frame_kernel.input_names`: joints, membership, mode selectors, held
command, path parameters, α, retreat depth, the smoothing's switch time and offset, the frame's pixel noise, the moving target's points) and the automaton's bookkeeping (mode, jump
counter, lock, the last processed image and its command, the prediction's start time), plus
per-run objects the reference backend reads (predictors, odometry estimates, the
smoothing offset; :meth:`RunStates.store` writes the kernels' forms of the first two, the
path parameters ``pp`` and the estimated world points ``pe``). :meth:`RunStates.state_of` and :meth:`RunStates.store` convert one
column from and to a ``DiscreteState``.

:func:`apply_jumps` is the jump of many runs at one frame: the rules of
:mod:`ebvs_hybrid.hybrid.jumps` (crossings, counters, events, the detector and its lock, Zeno),
then the resets of the runs that switched: :meth:`Automaton.enter` run by run (the plug-in's own
reset, on every backend: :meth:`RunStates.store` writes what it leaves into the kernel's
inputs), or, with ``vector_resets``, its form over arrays for the resets of the built-in
``hold`` and ``predict`` (:func:`vector_resets_cover`: OFF_HOLD; OFF_PREDICT on the seed's
straight path, the VVS of all entering runs at once, :func:`~ebvs_hybrid.servo.vvs.estimate_poses`,
bit for bit ``estimate_pose``; ON without smoothing).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ebvs_hybrid.engines.codegen.frame_kernel import SELECTORS, input_names
from ebvs_hybrid.engines.compiled_coverage import odometry_flow, planned_waypoints
from ebvs_hybrid.errors import VVSError
from ebvs_hybrid.hybrid import jumps
from ebvs_hybrid.hybrid.automaton import MODES, DiscreteState, Mode, Outcome
from ebvs_hybrid.hybrid.termination import CODES
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.servo import odometry
from ebvs_hybrid.servo.control import HoldFrame
from ebvs_hybrid.servo.fov_prediction import FovPredictor
from ebvs_hybrid.servo.path_params import (
    IDENTITY_PATH,
    N_PATH,
    path_alpha,
    path_alpha_one,
    prediction_params,
    predictor_params,
)
from ebvs_hybrid.servo.prediction import FeaturePredictor
from ebvs_hybrid.servo.vvs import estimate_poses

__all__ = ["RunStates", "apply_jumps", "vector_resets_cover", "OUTCOME_CODES"]

OUTCOME_CODES = CODES  # an outcome's integer code (ebvs_hybrid.hybrid.termination); 0: the run goes on
_SEL = {name: i for i, name in enumerate(SELECTORS)}
_PREDICTED = (Mode.OFF_PREDICT, Mode.OFF_ODOMETRY)  # the kernels' selector pred: the law on predicted features
_ARRAYS = ("mode", "j", "locked_until", "t_entry", "pred_t0", "has_pred", "last_t", "images", "run")
_COLUMNS = ("last_uv", "last_q", "v_last")
_OBJECTS = ("predictor", "wMo_est", "v_offset", "v_hold", "current")


class RunStates:
    """The discrete state of ``A`` active runs (column ``c`` is run ``run[c]`` of the batch)."""

    # Rows of one float block (set in __init__ by name): (size, A), or (A,) for scalars
    q: np.ndarray
    mem: np.ndarray
    sel: np.ndarray
    vh: np.ndarray
    pp: np.ndarray
    alpha: np.ndarray
    zr: np.ndarray
    sm: np.ndarray
    nz: np.ndarray
    pw: np.ndarray
    pe: np.ndarray
    pd: np.ndarray
    last_uv: np.ndarray
    last_q: np.ndarray
    v_last: np.ndarray
    locked_until: np.ndarray
    t_entry: np.ndarray
    pred_t0: np.ndarray
    last_t: np.ndarray
    qd: np.ndarray | None
    # Per-column Python objects (None where unused)
    predictor: list
    wMo_est: list
    v_offset: list
    v_hold: list
    current: list

    def __init__(self, aut, q0s: np.ndarray):
        sc = aut.scenario
        A, n, npts = q0s.shape[0], sc.q0.shape[0], sc.s_star.shape[1]
        self.aut = aut
        # the kernel's inputs (KernelSpec.inputs: the options' rows only where they are read)
        self.inputs = input_names(
            bool(sc.smooth_mu),
            bool(sc.uncertainty.pixel_noise_px),
            sc.target_motion is not None,
            odometry_flow(aut),
            planned_waypoints(aut),
            aut.plant.rate_state,
        )
        # the float rows in one block (views: one allocation for a single run)
        rows = {
            "q": n,
            "mem": 2 * npts,
            "sel": len(SELECTORS),
            "vh": 6,
            "pp": N_PATH,
            "alpha": 1,
            "zr": 1,
            "last_uv": 2 * npts,
            "last_q": n,
            "v_last": 6,
            "locked_until": 1,
            "t_entry": 1,
            "pred_t0": 1,
            "last_t": 1,
        }
        # qd: the joint rates' state w (n, A) when the servo has a lag or an acceleration limit
        # (Plant.rate_state): the arm at rest at the start, kept across jumps; else None
        self.qd = None
        opts = (
            ("sm", 8),
            ("nz", 2 * npts),
            ("pw", 3 * npts),
            ("pe", 3 * npts),
            ("pd", 6 * planned_waypoints(aut) + 6),
            ("qd", n),
        )
        rows.update({k: z for k, z in opts if k in self.inputs})
        block = np.zeros((sum(rows.values()), A))
        r = 0
        for name, z in rows.items():
            setattr(self, name, block[r : r + z] if z > 1 or name in self.inputs else block[r])
            r += z
        self.q[:] = q0s.T  # a copy: the runs write their joints here
        self.sel[_SEL["has_off"]] = aut.off_mode is not None
        self.pp[:] = np.array(IDENTITY_PATH)[:, None]
        self.zr[:] = np.inf
        self.mode = np.zeros(A, np.int8)
        self.j = np.zeros(A, np.int64)
        self.has_pred = np.zeros(A, bool)
        self.images = np.zeros(A, np.int64)
        self.run = np.arange(A)
        self.size = A
        for name in _OBJECTS:
            setattr(self, name, [None] * A)
        self.objects = False  # some column holds an object (store, current)

    def modes_changed(self):
        """Refresh the summaries of the modes (after jumps, or when runs left)."""
        m = self.mode
        self.size = m.size
        self.pred_cols = np.flatnonzero(m == jumps.PREDICT)
        self.n_on = int(np.count_nonzero(m == jumps.ON))

    @property
    def ins(self) -> list:
        """The backends' array inputs in the order of the kernel's (:func:`~ebvs_hybrid.engines.codegen.frame_kernel.input_names`)."""
        return [getattr(self, name) for name in self.inputs]

    def start(self, d0: DiscreteState, member: np.ndarray, z_retreat):
        """Frame 0: every run in the initial state ``d0`` (``Automaton.initial_state``: mode,
        counter, first lock) with its own membership ``(2N, A)`` and retreat depth ``(A,)``."""
        self.mode[:] = MODES.index(d0.mode)
        self.j[:], self.locked_until[:], self.t_entry[:], self.pred_t0[:] = (
            d0.j,
            d0.locked_until,
            d0.t_entry,
            d0.pred_t0,
        )
        self.mem[:] = member
        self.zr[0] = z_retreat
        self._selectors(slice(None))
        self.modes_changed()

    def take(self, keep: np.ndarray):
        """Keep the columns ``keep`` (C-contiguous arrays, as the kernel's column loop wants)."""
        if keep.size == 0:  # every run has ended
            self.run, self.size = self.run[:0], 0
            return
        for name in self.inputs + _COLUMNS:
            setattr(self, name, np.take(getattr(self, name), keep, axis=1))
        for name in _ARRAYS:
            setattr(self, name, getattr(self, name)[keep])
        if self.objects:  # only the runs reset by Automaton.enter (the reference backend) hold objects
            idx = keep.tolist()
            for name in _OBJECTS:
                lst = getattr(self, name)
                setattr(self, name, [lst[i] for i in idx])
        else:
            for name in _OBJECTS:
                setattr(self, name, [None] * keep.size)
        self.modes_changed()

    def record_images(self, t: float, meas: np.ndarray, v: np.ndarray, alive=None):
        """``Automaton.record_image`` for the columns in ON (and ``alive``): the measured
        features, the joints and the command of the image processed at ``t``."""
        if self.n_on == 0:
            return
        if alive is None and self.n_on == self.size:
            np.copyto(self.last_uv, meas)
            np.copyto(self.last_q, self.q)
            np.copyto(self.v_last, v)
            self.last_t.fill(t)
            self.images += 1
            return
        on = self.mode == jumps.ON
        if alive is not None:
            on &= alive
        np.copyto(self.last_uv, meas, where=on)
        np.copyto(self.last_q, self.q, where=on)
        np.copyto(self.v_last, v, where=on)
        self.last_t[on] = t
        self.images += on

    def set_prediction_alpha(self, t: float):
        """α of the running prediction of every column in OFF_PREDICT at ``t``."""
        pc = self.pred_cols
        if pc.size == self.size:
            a = self.alpha[0]
            np.subtract(t, self.pred_t0, out=a)
            np.maximum(a, 0.0, out=a)
            np.divide(a, -self.aut.scenario.beta_s, out=a)  # = -(τ/β): division is sign-symmetric
            np.expm1(a, out=a)
            np.negative(a, out=a)  # path_alpha, in place
        elif pc.size:
            self.alpha[0, pc] = path_alpha(t - self.pred_t0[pc], self.aut.scenario.beta_s)

    # ------------------------------------------------------ one column as a DiscreteState
    def state_of(self, c: int) -> DiscreteState:
        """Column ``c`` as a ``DiscreteState`` (the driver's own when it keeps one: ``current``)."""
        if self.current[c] is not None:
            return self.current[c]
        npts = self.mem.shape[0] // 2
        img: dict[str, Any] = {}
        if self.images[c] > 0:
            img = dict(
                last_uv=self.last_uv[:, c].reshape(2, npts).copy(),
                last_q=self.last_q[:, c].copy(),
                last_t=float(self.last_t[c]),
                v_last=self.v_last[:, c].copy(),
            )
        return DiscreteState(
            mode=MODES[self.mode[c]],
            member=(self.mem[:, c] > 0.5).reshape(npts, 2),
            j=int(self.j[c]),
            locked_until=float(self.locked_until[c]),
            predictor=self.predictor[c],
            wMo_est=self.wMo_est[c],
            v_offset=self.v_offset[c],
            pred_t0=float(self.pred_t0[c]),
            t_entry=float(self.t_entry[c]),
            v_hold=self.v_hold[c],
            **img,
        )

    def store(self, c: int, d: DiscreteState):
        """Column ``c`` from ``d`` (and the backends' inputs it fixes: selectors, held command)."""
        self.mode[c] = MODES.index(d.mode)
        self.mem[:, c] = d.member.ravel()
        self.j[c], self.locked_until[c], self.t_entry[c], self.pred_t0[c] = d.j, d.locked_until, d.t_entry, d.pred_t0
        self.objects = True
        if d.predictor is not self.predictor[c]:
            self._store_path(c, d.predictor)
        if self.current[c] is not None:
            self.current[c] = d
        if d.wMo_est is not None and d.wMo_est is not self.wMo_est[c] and "pe" in self.inputs:
            self.pe[:, c] = odometry.world_points(d.wMo_est, self.aut.scenario.P_o).ravel()  # the kernels' form
        self.predictor[c], self.wMo_est[c], self.v_offset[c] = d.predictor, d.wMo_est, d.v_offset
        self.v_hold[c] = d.v_hold
        if d.v_last is not None:  # a reset may change the held command (a plug-in's own enter)
            self.v_last[:, c] = d.v_last
        self.has_pred[c] = d.predictor is not None
        hold = d.mode is Mode.OFF_HOLD
        self.sel[_SEL["hold"], c], self.sel[_SEL["pred"], c] = hold, d.mode in _PREDICTED
        # Automaton.held_twist: the base-frame flange twist v_hold where the reset set one
        # (hold with hold_frame "base"), else the camera twist v_last (a trigger rule's hold)
        base = hold and d.v_hold is not None
        self.sel[_SEL["hold_base"], c] = base
        if hold:
            self.vh[:, c] = d.v_hold if base else d.v_last
        if self.aut.scenario.smooth_mu > 0:  # the kernels' smoothing: t_s, and the offset in ON only
            self.sm[1, c] = d.t_entry
            on = d.mode is Mode.ON and d.v_offset is not None
            self.sm[2:, c] = d.v_offset if on else 0.0

    def _store_path(self, c: int, pred):
        """The compiled backends' form of a new predictor: its (line's) path parameters ``pp``,
        and a planned path's waypoints ``pd``."""
        if type(pred) is FeaturePredictor:  # either path: the kernel has both (pp of 25)
            self.pp[:, c] = predictor_params(pred)
        elif isinstance(pred, FovPredictor) and "pd" in self.inputs:
            self.pp[:, c] = predictor_params(pred.line)
            self.pd[:, c] = pred.delta.ravel()

    @property
    def _hold_base(self) -> bool:
        return self.aut.scenario.hold_frame is HoldFrame.BASE

    def _selectors(self, cols):
        m = self.mode[cols]
        self.sel[_SEL["hold"], cols] = m == jumps.HOLD
        self.sel[_SEL["pred"], cols] = (m == jumps.PREDICT) | (m == jumps.ODOMETRY)
        self.sel[_SEL["hold_base"], cols] = (m == jumps.HOLD) & self._hold_base


def apply_jumps(states: RunStates, cols, t: float, new_mem, code, crossings, zeno, k: int, vector_resets: bool):
    """The jumps of the columns ``cols`` at frame ``k`` (``t = kT``) to the memberships
    ``new_mem`` (``(2N, A)`` booleans): crossings logged (``crossings.add``), counters, the
    detector, resets, the dwell lock and the Zeno test. A run whose reset fails (VVS) or that
    is Zeno gets its outcome in ``code``; a failed jump changes nothing and logs nothing.
    Returns the columns that switched mode."""
    aut = states.aut
    off = aut.off_mode
    new = new_mem[:, cols]
    plan = jumps.plan_jumps(
        states.mem[:, cols] > 0.5,
        new,
        states.j[cols],
        states.mode[cols],
        jumps.locked(t, states.locked_until[cols]),
        None if off is None else MODES.index(off),
    )
    sw = np.flatnonzero(plan.switched)
    failed = None
    if sw.size:
        failed = (_enter_vectorised if vector_resets else _enter_by_run)(states, cols, sw, plan, t, new)
    if failed is not None and failed.any():
        ok = ~failed
        code[cols[failed]] = OUTCOME_CODES[Outcome.VVS_FAILURE]
        keep = ok[plan.cols]
        plan_cols, cross = plan.cols[keep], (plan.cross_j[keep], plan.slots[keep], plan.into[keep], plan.event[keep])
        cols, new, plan_j, count, switched = cols[ok], new[:, ok], plan.j[ok], plan.count[ok], plan.switched[ok]
        plan_cols = _renumber(plan_cols, ok)
    else:
        plan_cols, cross = plan.cols, (plan.cross_j, plan.slots, plan.into, plan.event)
        plan_j, count, switched = plan.j, plan.count, plan.switched
    states.j[cols] = plan_j
    states.mem[:, cols] = new
    moved = cols[switched]
    if moved.size:
        states.locked_until[moved] = t + aut.scenario.dwell
        states.modes_changed()
    if plan_cols.size:
        crossings.add(t, states.run[cols[plan_cols]], *cross)
    jumped = np.flatnonzero(count > 0)
    if jumped.size:
        z = zeno.add(k, cols[jumped], count[jumped])
        if len(z):
            code[z] = OUTCOME_CODES[Outcome.ZENO]
    return moved


def vector_resets_cover(plugin) -> bool:
    """Whether :func:`_enter_vectorised` is the array form of ``plugin``'s resets: none (always
    ON), ``Hold.enter`` (the built-in ``hold``'s) or ``Predict.enter`` on the straight path of
    ``Automaton.straight_predictor`` (``predict``'s). Any other reset (a trigger rule's hold, a
    user plug-in's) is ``Automaton.enter`` run by run, on every backend.

    >>> from ebvs_hybrid.hybrid.strategies import plugin
    >>> [vector_resets_cover(plugin(s)) for s in ("ibvs", "hold", "predict", "predict-fov", "periodic")]
    [True, True, True, False, False]
    """
    from ebvs_hybrid.hybrid.strategies.hold import Hold
    from ebvs_hybrid.hybrid.strategies.predict import Predict

    cls = type(plugin)
    if plugin.off_mode is None:
        return True
    if plugin.off_mode is Mode.OFF_HOLD:
        return cls.enter is Hold.enter
    if plugin.off_mode is Mode.OFF_PREDICT:
        return cls.enter is Predict.enter and getattr(cls, "predictor", None) is Predict.predictor
    return False


def _renumber(plan_cols, ok):
    """Positions among the kept columns ``ok`` of the (kept) plan columns."""
    return (np.cumsum(ok) - 1)[plan_cols]


def _enter_by_run(states, cols, sw, plan, t, new):
    """``Automaton.enter`` for each switching run (the reference backend's resets)."""
    aut = states.aut
    failed = np.zeros(len(cols), bool)
    npts = new.shape[0] // 2
    for i in sw.tolist():
        c = int(cols[i])
        d = states.state_of(c).replace(member=new[:, i].reshape(npts, 2).copy(), j=int(plan.j[i]))
        obs = aut.plant.observe(states.q[:, c], t) if aut.scenario.smooth_mu > 0 else None
        try:
            d = aut.enter(d, MODES[plan.mode[i]], t, obs)
        except VVSError:
            failed[i] = True
            continue
        states.store(c, d.replace(locked_until=t + aut.scenario.dwell))
        if d.mode is Mode.OFF_PREDICT:  # the path's α at t, for a compiled backend's evaluation now
            states.alpha[0, c] = path_alpha_one(t - d.pred_t0, aut.scenario.beta_s)
    return failed


def _enter_vectorised(states, cols, sw, plan, t, new):
    """The resets of the switching runs over arrays (the compiled backends' cases)."""
    aut, sc = states.aut, states.aut.scenario
    failed = np.zeros(len(cols), bool)
    scol = cols[sw]
    mode_new = plan.mode[sw]
    pred = mode_new == jumps.PREDICT
    if pred.any():
        res = jumps.resumed(states.mode[scol], t, states.t_entry[scol], plan.j[sw]) & states.has_pred[scol]
        enter = sw[pred & ~res]
        if enter.size:
            pc = cols[enter]
            cMo_end = aut.cMo_end()
            # Automaton.enter: VVS from the goal pose on the last image's features (as measured)
            cMo, ok = estimate_poses(aut.camera_model, sc.P_o, states.last_uv[:, pc], cMo_end)
            failed[enter[~ok]] = True
            good = pc[ok]
            if good.size:
                states.pp[:, good] = prediction_params(cMo[ok], cMo_end)
                states.pred_t0[good] = states.last_t[good]
                states.has_pred[good] = True
        keep = ~failed[sw]
        scol, mode_new = scol[keep], mode_new[keep]
    states.mode[scol] = mode_new
    states.t_entry[scol] = t
    states._selectors(scol)
    hold_in = scol[mode_new == jumps.HOLD]
    if hold_in.size:
        states.vh[:, hold_in] = _held_commands(states, hold_in)
    pred_in = scol[mode_new == jumps.PREDICT]
    if pred_in.size:
        states.alpha[0, pred_in] = path_alpha(t - states.pred_t0[pred_in], sc.beta_s)
    return failed


def _held_commands(states, cols):
    """The held command of the runs entering OFF_HOLD: the last ON camera twist, or with
    ``hold_frame = "base"`` the flange twist in the base frame it asked for at the last
    image's joints (the hold plug-in's reset, with the same element-by-element functions)."""
    aut = states.aut
    v = states.v_last[:, cols]
    if aut.scenario.hold_frame is not HoldFrame.BASE:
        return v
    wRc = sm.compose_rotations(aut.scenario.robot.rotations(states.last_q[:, cols]), aut.eMc_model[:3, :3])
    return sm.flange_twists(wRc, aut.eMc_model, v)
