"""The compiled backends of the sampled engine: the frame kernel of
:mod:`~ebvs_hybrid.engines.codegen.frame_kernel` on the runs' columns.

:class:`CompiledBackend` (``backend="compiled"``) calls the compiled kernel: through its
buffer interface bound to the runs' arrays for one run (~1 µs a frame), through its C loop
over the columns for many (:class:`~ebvs_hybrid.jit.runtime.ColumnLoop`); without a C
compiler CasADi's own virtual machine runs the same instructions. :class:`VMBackend`
(``backend="vm"``) runs the kernel's instruction list on numpy arrays, one element per run
(:class:`~ebvs_hybrid.jit.runtime.NumpyVM`). Every path gives the same bits.

A column the kernel cannot finish is finished with the automaton's exact functions applied to
the kernel's values:

- a non-finite pixel: ``Regions.guards``, ``Automaton.fault_margins`` and the error of the
  automaton (NaN-propagating, as the reference backend);
- ``σ_min(cJ) < 0.02`` (no certificate): the SVD of the kernel's ``cJ`` for the singularity
  margin and ``robot.dls_inverse`` (damped least squares) for the joint rates;
- ``L̂ᵀL̂`` not positive definite: ``IBVSLaw.twist`` (``np.linalg.pinv``) on the kernel's
  controller features and depths.
"""

from __future__ import annotations

import numpy as np

from ebvs_hybrid.engines.codegen import kernel_parts as kp
from ebvs_hybrid.engines.codegen.frame_kernel import DLS_DAMPING, OUTPUTS, SIGMA_DLS, Flag, scenario_kernel
from ebvs_hybrid.engines.compiled_coverage import (
    odometry_flow,
    planned_waypoints,
    strategy_not_covered,
)
from ebvs_hybrid.engines.sampled.frame_backend import FrameBackend, FrameOutputs
from ebvs_hybrid.hybrid import jumps
from ebvs_hybrid.hybrid.automaton import SIGMA_SINGULAR
from ebvs_hybrid.jit.ops import NUMPY
from ebvs_hybrid.model import actuator
from ebvs_hybrid.model.geometry import transform_points
from ebvs_hybrid.servo import control, uncertainty

__all__ = ["CompiledBackend", "VMBackend", "dls_rates"]

_O = {name: i for i, name in enumerate(OUTPUTS)}
_MARGINS = slice(Flag.M_Z, Flag.M_RETREAT + 1)
_PARTIAL = {_O[k] for k in ("s_ctrl", "z_ctrl", "Pc", "J")}  # written only where needed unless full


def _why_not(scenario, strategy) -> str | None:
    """What the kernel does not model in this run (None: it covers it): a strategy whose
    flows it lacks (:func:`~ebvs_hybrid.engines.compiled_coverage.strategy_not_covered`) or a
    robot whose joints are not its DH rows. Every other scenario field is covered by
    construction (the kernel spec's constants, its per-frame inputs, or the drivers'):
    ``tests/test_coverage_fields.py`` moves each off its value."""
    try:
        import casadi  # noqa: F401
    except ImportError:
        return "CasADi is not installed"
    why = strategy_not_covered(strategy)
    if why is not None:
        return why
    if np.asarray(scenario.robot.dh).shape[0] != np.shape(scenario.q0)[0]:
        return "a robot whose joints are not its DH rows"
    return None


def dls_rates(J_cols, n, v_cols):
    """``(robot.dls_inverse(cJ) v, σ_min(cJ))`` of each column (``(n, m)``, ``(m,)``): the
    stacked SVD and products are the per-matrix LAPACK and BLAS calls of ``dls_inverse``."""
    Js = np.ascontiguousarray(J_cols.T).reshape(-1, 6, n)
    with np.errstate(invalid="ignore"):
        U, sv, Vt = np.linalg.svd(Js, full_matrices=False)
    smin = sv[:, -1]
    mu2 = np.where(smin >= SIGMA_DLS, 0.0, DLS_DAMPING**2 * (1.0 - (smin / SIGMA_DLS) ** 2))
    Dinv = (np.swapaxes(Vt, 1, 2) * (sv / (sv * sv + mu2[:, None]))[:, None, :]) @ np.swapaxes(U, 1, 2)
    return (Dinv @ np.ascontiguousarray(v_cols.T)[:, :, None])[:, :, 0].T, smin


class KernelOutputs(FrameOutputs):
    """The kernel's output buffers as :class:`FrameOutputs` (``finite`` read from its flags)."""

    __slots__ = ("flags",)

    @property
    def finite(self):
        return self.flags[Flag.FIN_QP] != 0


class CompiledBackend(FrameBackend):
    """The compiled frame kernel (see the module docstring)."""

    name = "compiled"
    vector_resets = True

    @classmethod
    def why_not(cls, scenario, strategy):
        return _why_not(scenario, strategy)

    def __init__(self, aut, states, full: bool = True):
        super().__init__(aut, states, full)
        kern = scenario_kernel(aut.scenario, odometry_flow(aut), planned_waypoints(aut))
        assert kern is not None  # why_not() admitted the scenario
        self.kern = kern
        self.spec = self.kern.spec
        self.all_bufs = _buffers(self.kern.out_sizes, states.size)  # column views of these follow the runs
        self.first = True  # the first frame writes every output (the driver reads its points)
        self.resize()

    def resize(self):
        A = self.states.size
        self.single = A == 1
        self.bufs = _buffers(self.kern.out_sizes, 1) if self.single else [b[:, :A] for b in self.all_bufs]
        self.out = KernelOutputs()
        self._views()
        if self.single:
            self.kern.bind(self.states.ins, self.bufs)
            self.ev = self.kern.ev

    def _views(self):
        b, o = self.bufs, self.out
        o.uv, o.Pc, o.guards, o.v, o.qn, o.s_ctrl = (b[_O[k]] for k in ("uv", "Pc", "guards", "v", "qn", "s_ctrl"))
        if self.spec.servo:  # qn's rows: [q + ∫w; w(T)] (frame_math)
            o.qn, o.qdn = o.qn[: self.spec.n], o.qn[self.spec.n :]
        o.ratio = b[_O["ratio"]][0]
        o.meas = np.empty_like(o.uv) if self.spec.noise else o.uv  # without noise the true image
        fl = b[_O["flags"]]
        o.margins, o.err = fl[_MARGINS], fl[Flag.ERR]
        o.flags, o.routine = fl, False
        self.flags = fl
        self.routine_flag = fl[Flag.ROUTINE]
        self.partial = [None if i in _PARTIAL else x for i, x in enumerate(b)]

    def _run_kernel(self, cols, full=False):
        if self.kern.columns is not None:
            self.kern.columns(self.states.ins, self.bufs if full or self.full or self.first else self.partial, cols)
            self.first = False
            return
        for c in range(self.states.size) if cols is None else np.asarray(cols).tolist():  # no C compiler: CasADi's VM
            self.kern.bind(
                [a[:, c : c + 1].copy() for a in self.states.ins], [np.empty((z, 1)) for z in self.kern.out_sizes]
            )
            self.kern.ev()
            for buf, res in zip(self.bufs, self.kern.outs):
                buf[:, c] = res[:, 0]

    def evaluate(self, t: float, cols=None) -> FrameOutputs:
        out = self.out
        if self.spec.smooth_mu:
            self.states.sm[0] = t  # the frame's time (in place: a single run's kernel reads this row)
        if self.spec.noise:  # the frame's pixel noise, the same draw for every run (Automaton.measure)
            self.states.nz[:] = self.aut.noise(t).reshape(-1, 1)
        if self.spec.moving:  # the target's points at t (Plant.target_pose), the same for every run
            plant = self.aut.plant
            self.states.pw[:] = transform_points(plant.target_pose(t), plant.P_o).reshape(-1, 1)
        if self.single:
            self.ev()
            out.routine = routine = cols is None and self.routine_flag[0] != 0
        else:
            self._run_kernel(cols)
            out.routine = routine = cols is None and bool(self.routine_flag.all())
        if not routine:
            self._finish(t, cols)
        if self.spec.noise:
            out.meas[:] = uncertainty.measured_features(NUMPY, out.uv, self.states.nz)
        return out

    def _finish(self, t, cols):
        """The exact functions for the columns the kernel could not finish."""
        fl, out, aut, st = self.flags, self.out, self.aut, self.states
        if (
            self.single
            and fl[Flag.FIN_UV, 0]
            and fl[Flag.CERT_J, 0]
            and (fl[Flag.CERT_L, 0] or st.mode[0] == jumps.HOLD)
        ):
            return  # the one run's frame is certified
        hold = st.mode == jumps.HOLD
        fin_qp, fin_uv = fl[Flag.FIN_QP] != 0, fl[Flag.FIN_UV] != 0
        bad = ~fin_uv | (fl[Flag.CERT_J] == 0) | (~hold & (fl[Flag.CERT_L] == 0))
        if cols is None:
            pick = bad
        else:
            pick = np.zeros(st.size, bool)
            pick[cols] = bad[cols]
        if not pick.any():
            return
        if not (self.full or self.single) and self.kern.columns is not None:
            self._run_kernel(np.flatnonzero(pick), full=True)  # the points, controller features, Jacobian
        for c in np.flatnonzero(pick & ~fin_uv).tolist():
            self._exact_image(c, t, bool(fin_qp[c]))
        J = self.bufs[_O["J"]]
        unc = pick & fin_uv & (fl[Flag.CERT_J] == 0)
        law = pick & fin_uv & ~hold & (fl[Flag.CERT_L] == 0)
        npts = self.spec.npts
        z = self.bufs[_O["z_ctrl"]]
        for c in np.flatnonzero(law).tolist():
            out.v[:, c] = aut.law.twist(out.s_ctrl[:, c].reshape(2, npts), z[:, c])
            if self.spec.smooth_mu:  # the kernel's smoothing term (zero offset outside ON)
                sm = st.sm[:, c]
                out.v[:, c] = control.smoothed_twist(NUMPY, self.spec.smooth_mu, t - sm[1], out.v[:, c], sm[2:])
        redo = np.flatnonzero(unc | law)
        if redo.size:  # one SVD: damped least squares, and σ_min for the singularity's margin
            rates, smin = self._redo_rates(J, redo, out.v[:, redo])
            performed, ratio = kp.actuate(NUMPY, self.spec, list(rates))
            if self.spec.servo:  # the rate state over the frame, as the kernel (actuator.servo_step)
                w_T, dq = actuator.servo_step(
                    NUMPY, list(st.qd[:, redo]), performed, self.spec.T, self.spec.lag_s, self.spec.qdd_max
                )
                out.qn[:, redo], out.qdn[:, redo] = st.q[:, redo] + np.array(dq), np.array(w_T)
            else:
                out.qn[:, redo] = st.q[:, redo] + aut.scenario.frame_period * np.array(performed)
            out.ratio[redo] = ratio
            out.margins[3, redo] = np.where(unc[redo], smin - SIGMA_SINGULAR, out.margins[3, redo])

    def _redo_rates(self, J, redo, v):
        """``dls_rates`` of the columns ``redo``: on the kernel's (true) ``cJ``, or with a hand-eye
        error the rates on the controller's ``cJ`` (``Plant.joint_rates``) and σ_min of the true one."""
        n = self.spec.n
        if self.spec.cMe_model is None:
            return dls_rates(J[:, redo], n, v)
        robot, eMc_m, q = self.aut.scenario.robot, self.aut.eMc_model, self.states.q
        Jm = np.stack([robot.jacobc(q[:, c], eMc_m).ravel() for c in redo.tolist()], axis=1)
        rates, _ = dls_rates(Jm, n, v)
        with np.errstate(invalid="ignore"):
            smin = np.linalg.svd(np.ascontiguousarray(J[:, redo].T).reshape(-1, 6, n), compute_uv=False)[:, -1]
        return rates, smin

    def _exact_image(self, c, t, fin_qp):
        """A column with a non-finite pixel: the automaton's NaN-propagating functions."""
        from ebvs_hybrid.servo.plant import Observation

        aut, out, st = self.aut, self.out, self.states
        npts = self.spec.npts
        uv = out.uv[:, c].reshape(2, npts)
        out.guards[:, c] = aut.regions.guards(uv).ravel()
        out.err[c] = aut.error_inf(uv)
        with np.errstate(invalid="ignore"):
            out.margins[1, c] = np.min(aut.scenario.camera.border_margin(uv))  # NaN-propagating
        if fin_qp:
            obs = Observation(cMo=None, P_c=out.Pc[:, c].reshape(3, npts), uv=uv, q=st.q[:, c], t=t)
            out.margins[:, c] = aut.fault_margins(st.q[:, c], obs, z_retreat=float(st.zr[0, c]))


def _buffers(sizes, A):
    """NaN arrays ``(z, A)`` for the sizes, views of one block."""
    block = np.full((sum(sizes), A), np.nan)
    out, r = [], 0
    for z in sizes:
        out.append(block[r : r + z])
        r += z
    return out


def _numpy_vm(kern):
    """The kernel's :class:`~ebvs_hybrid.jit.runtime.NumpyVM` (built once per kernel)."""
    from ebvs_hybrid.jit.runtime import NumpyVM

    vm = getattr(kern, "numpy_vm", None)
    if vm is None:
        vm = kern.numpy_vm = NumpyVM(kern.function)
    return vm


class VMBackend(CompiledBackend):
    """The frame kernel's instruction list on numpy arrays (the compiled kernel's bits)."""

    name = "vm"

    def __init__(self, aut, states, full: bool = True):
        FrameBackend.__init__(self, aut, states, full)
        kern = scenario_kernel(aut.scenario, odometry_flow(aut), planned_waypoints(aut))
        assert kern is not None  # why_not() admitted the scenario
        self.kern = kern
        self.spec = self.kern.spec
        self.vm = _numpy_vm(self.kern)
        self.resize()

    def resize(self):
        self.bufs = _buffers(self.kern.out_sizes, self.states.size)
        self.out = KernelOutputs()
        self._views()
        self.single, self.full = False, True

    def _run_kernel(self, cols, full=False):
        ins = self.states.ins
        if cols is None:
            for buf, res in zip(self.bufs, self.vm(ins, self.states.size)):
                buf[:] = res
            return
        cols = np.asarray(cols)
        for buf, res in zip(self.bufs, self.vm([a[:, cols] for a in ins], cols.size)):
            buf[:, cols] = res
