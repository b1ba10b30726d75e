"""The image clocks of many runs: a trigger rule's sampler (:class:`~ebvs_hybrid.hybrid.triggers.Sampler`)
over the columns of the frame loop's arrays (:class:`~ebvs_hybrid.engines.sampled.frame_loop.FrameLoop`).

At a frame each active run's clock says whether this frame is a check (``k ≥ next_check``)
and, at a check, whether the rule processes the image (the first image always; ``wants`` of
the rule on the measured features and those of the last image, ``RunStates.last_uv``). A run
whose mode is not what the clock says switches: to ``ON`` (``t_entry = t``), or into the
plug-in's OFF mode by its reset (``TriggerPlugin.enter``'s array form: the held command is
the last image's camera twist; any other reset by ``Automaton.enter``'s plug-in, run by run).
These switches are the sampler's, not jumps: no crossing, no counter, no lock. After an image
the rule schedules the next check (``frames_after_image``, run by run where it reads the
image: the self-triggered bound). Each step is the single-run driver's ``SingleRun._sample``
on the same values, so a run gives the same frames in a batch and alone.

>>> import numpy as np
>>> from ebvs_hybrid.hybrid.automaton import Automaton
>>> from ebvs_hybrid.scenario.definition import load_scenario
>>> clocks = ImageClocks(Automaton(load_scenario("paper-5.1").replace(image_every=3), "periodic"), 2)
>>> clocks.next_check.tolist(), clocks.every
([0, 0], 3)
"""

from __future__ import annotations

import numpy as np

from ebvs_hybrid.engines.codegen.frame_kernel import SELECTORS
from ebvs_hybrid.hybrid import jumps
from ebvs_hybrid.hybrid.automaton import Mode
from ebvs_hybrid.hybrid.strategies.triggered import TriggerPlugin
from ebvs_hybrid.hybrid.triggers import Periodic, Threshold, TriggerRule

__all__ = ["ImageClocks"]

_SEL = {name: i for i, name in enumerate(SELECTORS)}


class ImageClocks:
    """The samplers of ``A`` runs of one automaton (its plug-in has a ``sampler``)."""

    def __init__(self, aut, A: int):
        self.aut = aut
        sampler = aut.plugin.sampler(aut)
        self.rule = sampler.rule
        self.s_star = sampler.s_star
        self.next_check = np.zeros(A, np.int64)
        # the rule's constant schedule after an image (periodic: m, threshold: 1), else None: run by run
        rule = self.rule
        self.every = rule.m if isinstance(rule, Periodic) else (1 if isinstance(rule, Threshold) else None)
        self.always = type(rule).wants is TriggerRule.wants  # no test at a check: every check is an image
        self.needs_points = self.every is None  # the schedule reads the image's depths (the backend's points)
        self.vector_enter = (
            type(aut.plugin).enter is TriggerPlugin.enter
            and aut.off_mode is Mode.OFF_HOLD
            and not aut.scenario.smooth_mu
        )

    def take(self, keep: np.ndarray):
        self.next_check = self.next_check[keep]

    def apply(self, states, backend, k: int, t: float, out, alive):
        """The clocks at frame ``k`` for the columns ``alive`` (booleans): the switches, the
        new modes' values (``out`` evaluated again where a run switched) and the next checks."""
        npts = self.s_star.shape[1]
        due = alive & (k >= self.next_check)
        image = due.copy()
        if not self.always:
            for c in np.flatnonzero(due & (states.images > 0)).tolist():
                s = out.meas[:, c].reshape(2, npts)
                image[c] = self.rule.wants(s, states.last_uv[:, c].reshape(2, npts), self.s_star)
        self.next_check[due & ~image] = k + 1
        on = states.mode == jumps.ON
        switch = np.flatnonzero(alive & (on != image))
        if switch.size:
            self._switch(states, switch, image[switch], t)
            states.modes_changed()
            out = backend.evaluate(t, switch)
        imaged = np.flatnonzero(image)
        if imaged.size:
            if self.every is not None:
                self.next_check[imaged] = k + self.every
            else:
                Z = out.Pc[2 * npts :] * self.aut.depth_scale
                for c in imaged.tolist():
                    s_k = out.meas[:, c].reshape(2, npts)
                    w = None if states.qd is None else states.qd[:, c]  # the servo's rates, when a state
                    nxt = self.rule.frames_after_image(self.aut, s_k, Z[:, c], out.v[:, c], states.q[:, c], w)
                    self.next_check[c] = k + nxt
        return out

    def _switch(self, states, cols, to_on, t):
        """The sampler's switches of the columns ``cols`` (to ON where ``to_on``, else into OFF)."""
        aut = self.aut
        if self.vector_enter:
            on, off = cols[to_on], cols[~to_on]
            states.mode[on], states.mode[off] = jumps.ON, jumps.HOLD
            states.t_entry[cols] = t
            for name in ("hold", "pred", "hold_base"):
                states.sel[_SEL[name], cols] = 0.0
            states.sel[_SEL["hold"], off] = 1.0  # the camera twist of the last image (v_hold unset)
            states.vh[:, off] = states.v_last[:, off]
            for c in off.tolist():
                states.v_hold[c] = None
            return
        for c, up in zip(cols.tolist(), to_on.tolist()):
            d = states.state_of(c)
            d = d.replace(mode=Mode.ON, t_entry=t) if up else aut.plugin.enter(aut, d, t, False)
            states.store(c, d)
