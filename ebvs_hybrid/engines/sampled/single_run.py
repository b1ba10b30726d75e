"""The sampled engine's frame loop of one run (:func:`~ebvs_hybrid.engines.sampled.driver.run_sampled`).

The per-frame sequence of :mod:`~ebvs_hybrid.engines.sampled.frame_loop` (non-finite state, jump,
faults, the image, the sample, convergence and timeout, the step) on one run whose discrete
state is the automaton's own :class:`~ebvs_hybrid.hybrid.automaton.DiscreteState`: the membership
and the jump by ``Automaton.jump_set`` and ``Automaton.jump_map`` (its resets, the strategy
plug-ins), the Zeno test by ``is_zeno``, the outcome by ``termination.terminal``. The
numbers of a frame come from the backend, on the one-column arrays of a
:class:`~ebvs_hybrid.engines.sampled.runs.RunStates` that the driver updates at each jump.

It is a second driver because the first, over arrays of runs, costs about three times as much
per frame on one run (numpy's per-call overhead at every jump); both drivers call the same
backends, rules and reset arithmetic, so a run gives the same bits in a batch and alone.
"""

from __future__ import annotations

import numpy as np

from ebvs_hybrid.engines.sampled.runs import RunStates
from ebvs_hybrid.errors import VVSError
from ebvs_hybrid.hybrid import jumps
from ebvs_hybrid.hybrid.automaton import Mode, is_zeno
from ebvs_hybrid.hybrid.termination import terminal
from ebvs_hybrid.hybrid.wake import wake_jump
from ebvs_hybrid.servo.latency import CommandQueue, Latency
from ebvs_hybrid.servo.path_params import path_alpha_one
from ebvs_hybrid.servo.plant import Observation

__all__ = ["SingleRun"]


class SingleRun:
    """The frame loop of the run starting at ``q0`` of one automaton on a backend class,
    into a :class:`~ebvs_hybrid.engines.sampled.records.RunRecord`."""

    def __init__(self, aut, backend_cls, q0: np.ndarray, record):
        self.aut, self.record = aut, record
        self.states = RunStates(aut, np.asarray(q0, dtype=float)[None, :])
        self.backend = backend_cls(aut, self.states)
        self.T = aut.scenario.frame_period
        self.npts = aut.scenario.s_star.shape[1]
        self.jump_times: list[float] = []
        self.last_on, self.synced = -1, -1  # the last ON frame, and the one d's image is from
        self.sampler = aut.plugin.sampler(aut)  # a trigger rule's image clock, or None
        self.latency = Latency.of(aut.scenario)
        self.queue = CommandQueue() if self.latency.active else None  # the commands not acting yet
        self.sensor = None  # the event camera between frames (engines/sampled/event_sensor.py), or None
        self.woken = None  # this frame's wake: the mark that woke an OFF mode (0-based), or None

    def run(self):
        """Run to the end; the record holds the outcome."""
        aut, st, rec, T = self.aut, self.states, self.record, self.T
        self._start()
        tol, k_max = aut.scenario.tolerance_px, int(np.ceil(aut.scenario.t_max / T))
        q_prev, servo = st.q[:, 0].copy(), None
        for k in range(k_max + 1):
            t = k * T
            if self.sensor is not None and k > 0 and np.all(np.isfinite(st.q[:, 0])):
                self.sensor.advance(t - T, q_prev, t, st.q[:, 0], servo)
            if self.mode == jumps.PREDICT:
                st.alpha[0, 0] = path_alpha_one(t - self.d.pred_t0, aut.scenario.beta_s)
            out = self.backend.evaluate(t)
            # the event camera's wake (hybrid/wake.py): a frame to decide even if routine
            self.woken = None if self.sensor is None or k == 0 else self.sensor.wake(self.d, t, st.q[:, 0])
            if self.woken is not None and out.routine:
                out = self.backend.evaluate(t, [0])  # the frame's exact values (margins, guards)
            outcome = None if k > 0 and out.routine else self._decide(k, t, out)
            if outcome is None and self.sampler is not None:
                out = self._sample(k, t, out)
            rec.sample(k, self.d.j, self.mode, ended=outcome is not None)
            if outcome is None:
                if self.mode == jumps.ON:
                    self.last_on = k
                    rec.images += 1
                if not out.routine or k >= k_max:  # a routine frame has not converged
                    conv = np.nan if out.routine else tol - out.err[0]
                    v_norm = np.linalg.norm(out.v[:, 0]) if k >= k_max else np.inf
                    outcome = terminal(conv=conv, t=k, t_max=k_max, v_norm=v_norm)
            if outcome is not None:
                rec.finish(k, outcome)
                return rec
            q_prev = st.q[:, 0].copy()
            w_prev = None if st.qd is None else st.qd[:, 0].copy()  # the servo's rates at the frame's start
            if self.queue is None:
                v_step = out.v[:, 0].copy()
                np.copyto(st.q, out.qn)
                if st.qd is not None:
                    np.copyto(st.qd, out.qdn)
            else:
                v_step = self._delayed_step(k, out)
            servo = None if w_prev is None else (w_prev, v_step)  # the event camera's intra-frame path
        return rec

    def _delayed_step(self, k, out):
        """The step with a delay or processing time (:mod:`ebvs_hybrid.servo.latency`): the
        frame's new command joins the queue, the joints move on the frame's average acting one
        (returned)."""
        aut, lat, v = self.aut, self.latency, out.v[:, 0]
        if self.mode == jumps.ON:
            self.queue.push(k + lat.image_frames(out.meas[:, 0].reshape(2, self.npts)), v)
        elif not (self.mode == jumps.HOLD and self.d.v_hold is None):  # a held camera twist is no new command
            self.queue.push(k + lat.command_frames(), v)
        st = self.states
        q = st.q[:, 0].copy()
        v_acting = self.queue.average(float(k), k + 1.0)
        if st.qd is None:
            st.q[:, 0] = q + self.T * aut.plant.joint_rates(q, v_acting)
            return v_acting
        st.qd[:, 0], dq = aut.plant.servo_step(st.qd[:, 0], aut.plant.commanded_rates(q, v_acting), self.T)
        st.q[:, 0] = q + dq
        return v_acting

    def _start(self):
        """Frame 0: ``Automaton.initial_state`` (its membership and first lock)."""
        aut, st, npts = self.aut, self.states, self.npts
        out = self.backend.evaluate(0.0)
        obs = Observation(
            cMo=None,
            P_c=out.Pc[:, 0].reshape(3, npts).copy(),
            uv=out.uv[:, 0].reshape(2, npts).copy(),
            q=st.q[:, 0].copy(),
            t=0.0,
        )
        self.d = aut.initial_state(obs)
        self.record.bind(st.q, out, st.qd)
        st.start(self.d, self.d.member.reshape(-1, 1), aut.retreat_depth(out.Pc[2 * npts :]))
        st.current[0], st.objects = self.d, True  # the reference backend reads the automaton's state itself
        self.mode = int(st.mode[0])
        if aut.scenario.sensor.is_event_camera:
            from ebvs_hybrid.engines.sampled.event_sensor import EventSensorLoop

            self.sensor = self.record.sensor = EventSensorLoop(aut, st.q[:, 0].copy())

    def _decide(self, k, t, out):
        """Steps 1-3 of the frame: a non-finite state (no jump taken), the jump (its VVS and
        Zeno verdicts), the faults: an outcome in the one order, or None."""
        finite = bool(out.finite[0])
        failed = zeno = False
        if finite and k > 0:
            out, failed, zeno = self._jump(k, t, out)
        return terminal(out.margins[:, 0], finite=finite, vvs_failed=failed, zeno=zeno)

    def _jump(self, k, t, out):
        """Step 2: the jump, if ``(q, d)`` is in the jump set: ``(out, vvs_failed, zeno)``
        (``out`` evaluated again in a new mode)."""
        aut, st, d = self.aut, self.states, self.d
        member, due = aut.jump_set(d, t, out.guards[:, 0].reshape(self.npts, 2), jumps.DEAD_ZONE_PX)
        woken = None if due else self.woken
        if not due and woken is None:
            return out, False, False
        d = self._synced(d)
        obs = aut.plant.observe(st.q[:, 0].copy(), t) if aut.scenario.smooth_mu > 0 else None
        try:
            d2, logged = aut.jump_map(d, t, member, obs) if due else wake_jump(aut, d, t, woken, obs)
        except VVSError:
            return out, True, False
        self.record.crossings.extend(logged)
        self.jump_times.extend([t] * (d2.j - d.j))
        self.d = d2
        st.store(0, d2)
        self.mode = int(st.mode[0])
        if d2.mode is not d.mode:
            if self.mode == jumps.PREDICT:
                st.alpha[0, 0] = path_alpha_one(t - d2.pred_t0, aut.scenario.beta_s)
            out = self.backend.evaluate(t, [0])
        return out, False, is_zeno(self.jump_times, aut.scenario.zeno_jumps, aut.scenario.zeno_window)

    def _sample(self, k, t, out):
        """A trigger rule's frame (:mod:`ebvs_hybrid.hybrid.triggers`): ON when the rule processes
        this frame, else the held command; the switch is the sampler's, not a jump."""
        aut, st, sm, npts = self.aut, self.states, self.sampler, self.npts
        due = sm.due(k)
        image = due and sm.decide(k, out.meas[:, 0].reshape(2, npts))
        if due and not image:
            sm.skipped(k)
        if (self.mode == jumps.ON) != image:
            d = self._synced(self.d)
            d = d.replace(mode=Mode.ON, t_entry=t) if image else aut.plugin.enter(aut, d, t, False)
            self.d = d
            st.store(0, d)
            self.mode = int(st.mode[0])
            out = self.backend.evaluate(t, [0])
        if image:
            Z = out.Pc[2 * npts :, 0] * aut.depth_scale
            w = None if st.qd is None else st.qd[:, 0]  # the servo's rates in transit, when a state
            sm.imaged(aut, k, out.meas[:, 0].reshape(2, npts), Z, out.v[:, 0], st.q[:, 0], w)
        return out

    def _synced(self, d):
        """``d`` with the last processed image (``Automaton.record_image``, done lazily)."""
        k = self.last_on
        if k < 0 or k == self.synced:
            return d
        rec = self.record
        self.synced = k
        return d.replace(
            last_uv=rec.MEAS[k].reshape(2, self.npts).copy(),
            last_q=rec.Q[k].copy(),
            last_t=k * self.T,
            v_last=rec.V[k].copy(),
        )
