"""The sampled engine's frame sequence, and its driver over the arrays of ``A`` runs
(:func:`~ebvs_hybrid.engines.sampled.batch.simulate_batch`; a single run is driven through the same
sequence by :class:`~ebvs_hybrid.engines.sampled.single_run.SingleRun`).

All runs share the frame clock ``t_k = kT``. At frame ``k``, for every active run:

1. the backend evaluates the frame (:class:`~ebvs_hybrid.engines.sampled.frame_backend.FrameBackend`);
   a non-finite state ends the run (``non_finite_state``);
2. from the first frame on, ``Automaton.update_membership`` of the backend's guards (with
   the frames' dead zone); a run whose membership changed, or whose free detector wants another
   mode, jumps (:func:`~ebvs_hybrid.engines.sampled.runs.apply_jumps`: crossings, detector, dwell,
   resets, Zeno); the runs that switched mode are evaluated again (the new mode's twist);
3. the fault margins (the first negative one in ``FAULTS`` order ends the run; the verdicts of
   steps 1-3 and 6 are one call of :func:`~ebvs_hybrid.hybrid.termination.terminal_codes`, the
   one order);
4. a trigger rule's image clock (:class:`~ebvs_hybrid.engines.sampled.image_clocks.ImageClocks`,
   the runs that go on): the check, the switch to ON or the held command, the next check; then
   ON: the image is processed (``Automaton.record_image``);
5. the sample is recorded (a run that ended above records its state with a NaN twist);
6. ``‖s - s*‖∞`` below the tolerance: ``converged``; at ``t_max``: ``local_minimum`` or
   ``timeout``;
7. the joints step: ``q ← q + T cJ(q)⁺ v`` (the backend's ``qn``; with the servo's rate state
   also ``w ← qdn``, :func:`~ebvs_hybrid.model.actuator.servo_step`).

When the backend reports a *routine* frame (nothing to decide for any run) steps 1–3 and 6
reduce to the frame's recording and the step. Runs that end leave the arrays.
"""

from __future__ import annotations

import numpy as np

from ebvs_hybrid.engines.sampled.image_clocks import ImageClocks
from ebvs_hybrid.engines.sampled.runs import RunStates, apply_jumps, vector_resets_cover
from ebvs_hybrid.hybrid import jumps
from ebvs_hybrid.hybrid.modes import Outcome
from ebvs_hybrid.hybrid.termination import AT_STATE, CODES, OUTCOMES, terminal_codes
from ebvs_hybrid.servo.plant import Observation

__all__ = ["FrameLoop"]

_VVS, _ZENO = CODES[Outcome.VVS_FAILURE], CODES[Outcome.ZENO]
_AT_STATE = np.zeros(len(OUTCOMES), bool)  # by code: the outcome ends the run at the state itself
_AT_STATE[[CODES[o] for o in AT_STATE]] = True


class FrameLoop:
    """The frame loop of the runs starting at ``q0s`` (``(A, n)``) of one automaton, on a
    backend class, into a record (:mod:`~ebvs_hybrid.engines.sampled.records`). ``admit(q0s, uv,
    Pc)``, when given, says from the first frame's values which starts are runs (the others
    are left out of the record)."""

    def __init__(self, aut, backend_cls, q0s: np.ndarray, record, admit=None):
        sc = aut.scenario
        self.aut, self.record = aut, record
        self.states = RunStates(aut, np.asarray(q0s, dtype=float))
        # a trigger rule's image clock per run (the sampler's switches after the frame's verdicts)
        self.clocks = ImageClocks(aut, self.states.size) if aut.plugin.sampler(aut) is not None else None
        # the metrics need no controller features (nor points, but for a clock that reads the image's depths)
        full = self.clocks is not None and self.clocks.needs_points
        self.backend = backend_cls(aut, self.states, full=full)
        # the resets over arrays where they are the plug-in's (else Automaton.enter, run by run)
        # (and with smoothing: the ON reset's offset is Automaton.enter's, from the state there)
        self.vector_resets = self.backend.vector_resets and vector_resets_cover(aut.plugin) and not sc.smooth_mu
        self.T, self.tolerance = sc.frame_period, sc.tolerance_px
        self.k_max = int(np.ceil(sc.t_max / self.T))
        self.off_code = None if aut.off_mode is None else jumps.MODE_CODES.index(aut.off_mode.value)
        self.zeno = jumps.ZenoCounter(self.states.size, sc.zeno_jumps, sc.zeno_window, self.T)
        self.sel = slice(None)  # the record's columns of the active runs
        self.admit = admit

    def run(self):
        """Run every run to its end; the record holds the outcome."""
        self._start()
        for k in range(self.k_max + 1):
            if self.states.size == 0:
                break
            self._frame(k)
        self.record.crossings.close()
        return self.record

    def _start(self):
        """Frame 0: the automaton's initial state (membership, first lock) of each run."""
        st, aut = self.states, self.aut
        out = self.backend.evaluate(0.0)
        uv, Pc = out.uv.copy(), out.Pc.copy()
        if self.admit is not None:
            keep = np.flatnonzero(self.admit(st.q.T, uv, Pc))
            if keep.size < st.size:
                uv, Pc = uv[:, keep], Pc[:, keep]
                self._drop(keep)
        if st.size == 0:
            return
        npts = uv.shape[0] // 2
        uv = uv.reshape(2, npts, -1).transpose(0, 2, 1)  # (2, A, N): A images
        d0 = aut.initial_state(Observation(cMo=None, P_c=Pc[:, 0].reshape(3, npts), uv=uv[:, 0], q=st.q[:, 0], t=0.0))
        st.start(d0, aut.regions.membership(uv).reshape(st.size, 2 * npts).T, aut.retreat_depth(Pc[2 * npts :]))

    def _frame(self, k: int):
        st, T = self.states, self.T
        t = k * T
        st.set_prediction_alpha(t)
        out = self.backend.evaluate(t)
        last = k >= self.k_max
        if out.routine and k > 0:  # nothing to decide but the clock (no run has converged)
            if self.clocks is not None:
                out = self.clocks.apply(st, self.backend, k, t, out, np.ones(st.size, bool))
            code = terminal_codes(t=k, t_max=self.k_max, v_norm=np.linalg.norm(out.v, axis=0)) if last else None
            ended = None
        else:
            # Steps 1-3 and 6 in the one order (ebvs_hybrid.hybrid.termination): a non-finite
            # state takes no jump; the jumps' verdicts (VVS, Zeno), the faults, convergence, the
            # clock. The runs that end at the state (all but converged and the end of time) record
            # it with a NaN twist and process no image.
            finite = np.array(out.finite, bool)
            code = np.where(finite, 0, CODES[Outcome.NON_FINITE]).astype(np.int8)
            if k > 0:
                out = self._jumps(k, t, out, code)
            jumped = code
            code = self._codes(k, out, finite, jumped, last)
            ended = _AT_STATE[code]
            if self.clocks is not None:  # the runs that go on sample (SingleRun._sample), then the end of time
                out = self.clocks.apply(st, self.backend, k, t, out, ~ended)
                if last:
                    code = self._codes(k, out, finite, jumped, last)
        alive = None if ended is None or not ended.any() else ~ended
        st.record_images(t, out.meas, out.v, alive)
        self.record.sample(k, self.sel, st, out, None if alive is None else ended)
        if code is None:
            np.copyto(st.q, out.qn)
            if st.qd is not None:
                np.copyto(st.qd, out.qdn)
            return
        done = code != 0
        np.copyto(st.q, out.qn, where=~done)
        if st.qd is not None:
            np.copyto(st.qd, out.qdn, where=~done)
        if done.any():
            self._leave(k, code, done, out)

    def _codes(self, k, out, finite, jumped, last):
        """The outcome codes of the frame in the one order (the jumps' verdicts in ``jumped``)."""
        return terminal_codes(
            out.margins,
            self.tolerance - out.err,
            finite,
            jumped == _VVS,
            jumped == _ZENO,
            k,
            self.k_max,
            np.linalg.norm(out.v, axis=0) if last else np.inf,
        )

    def _jumps(self, k, t, out, code):
        """Step 2 of the frame: memberships, the jumps that are due, the new modes' values."""
        st, aut = self.states, self.aut
        old = st.mem > 0.5
        new = aut.update_membership(old, out.guards, jumps.DEAD_ZONE_PX)
        free = ~jumps.locked(t, st.locked_until)
        due = (new != old).any(axis=0) | (free & (jumps.target_modes(new, self.off_code) != st.mode))
        cols = np.flatnonzero(due & (code == 0))
        if cols.size:
            moved = apply_jumps(st, cols, t, new, code, self.record.crossings, self.zeno, k, self.vector_resets)
            if moved.size:
                out = self.backend.evaluate(t, moved)
        return out

    def _leave(self, k, code, done, out):
        """The runs that ended at frame ``k`` leave the arrays."""
        st = self.states
        idx = np.flatnonzero(done)
        self.record.finish(k, st.run[idx], idx, code, st, out)
        self._drop(np.flatnonzero(~done))

    def _drop(self, keep):
        """Keep the columns ``keep`` of the arrays (the other runs have ended)."""
        self.states.take(keep)
        self.record.take(keep)
        self.zeno.take(keep)
        if self.clocks is not None:
            self.clocks.take(keep)
        self.sel = self.states.run.copy()
        if keep.size:
            self.backend.resize()
