"""The continuous engine's timed stops of a trigger rule: image instants and delayed commands.

A strategy with an image clock (:meth:`StrategyPlugin.sampler
<ebvs_hybrid.hybrid.strategies.base.StrategyPlugin.sampler>`: ``periodic``, ``threshold``,
``self-triggered``) flows in ``OFF_HOLD`` between images; the arc stops at each instant the rule
checks (a frame instant) as it stops at the end of a dwell lock, and an image processed there
is one ``ON`` sample (IBVS on it, eq. 1) followed by the hold of its command. With a delay or a
processing time (:mod:`ebvs_hybrid.servo.latency`) the image's command joins a queue and the
held command changes at its activation, one more timed stop. For any other strategy a delay
would make the continuous ON flow a delay differential equation: :func:`image_clock` refuses it.
The clock reads and writes the run only through its model (``observe``, ``set_state``) and the
automaton, so it is the same on the reference and the compiled model.

Example
-------
>>> from ebvs_hybrid.hybrid.automaton import Automaton
>>> from ebvs_hybrid.scenario.definition import load_scenario
>>> image_clock(Automaton(load_scenario("paper-5.1"), "hold")) is None
True
>>> image_clock(Automaton(load_scenario("paper-5.1"), "periodic")).next_stop(0.0, 30.0)
0.0
"""

from __future__ import annotations

import numpy as np

from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.hybrid.modes import Mode
from ebvs_hybrid.servo.latency import CommandQueue, Latency

__all__ = ["ImageClock", "image_clock"]


def image_clock(aut) -> ImageClock | None:
    """The run's clock (None: the regions decide, no timed stops but the locks); a
    :class:`ModelError` for a delay with a strategy that has no image clock."""
    sc = aut.scenario
    sampler = aut.plugin.sampler(aut)
    latency = Latency.of(sc)
    if latency.active and sampler is None:
        raise ModelError(
            "timing.delay_s",
            f"{sc.delay_s} (processing {sc.processing_s} s, {sc.processing_px_s} s/px)",
            "no delay or processing time on the continuous engine but for periodic, threshold and "
            "self-triggered (their held commands; a delayed continuous ON flow is a delay differential "
            "equation): the sampled engine models it for every strategy",
        )
    return None if sampler is None else ImageClock(aut, sampler, latency)


class ImageClock:
    """One run's image instants and command queue on the arc ``arc`` (the driver's ``_Arc``:
    ``record``, ``model``)."""

    def __init__(self, aut, sampler, latency: Latency):
        self.aut, self.sampler, self.latency = aut, sampler, latency
        self.T = aut.scenario.frame_period
        self.queue = CommandQueue() if latency.active else None  # the commands not acting yet

    def start(self, arc, d, t: float, q):
        """The first image (its ON sample is recorded already); at rest until its command acts."""
        if self.queue is not None:
            d = d.replace(v_last=np.zeros(6))
        return self.sample(arc, d, t, q, recorded=True) if np.all(np.isfinite(q)) else d

    def next_stop(self, t: float, t_end: float) -> float:
        """The segment's end: ``t_end`` or the next check instant or activation, the earliest."""
        t_end = min(t_end, self.sampler.next_check * self.T)
        if self.queue is not None:
            t_end = min(t_end, self.queue.next_change(t / self.T) * self.T)
        return t_end

    def stop(self, arc, d, t: float, q):
        """A timed stop: a delayed command starts acting, and/or a check instant."""
        if self.queue is not None:
            v = self.queue.acting(t / self.T)
            if not np.array_equal(v, d.v_last):
                d = d.replace(v_last=v)
                arc.model.set_state(d)
                arc.record(t, q, d)
        k = int(round(t / self.T))
        if k * self.T == t and self.sampler.due(k):
            d = self.sample(arc, d, t, q)
        return d

    def sample(self, arc, d, t: float, q, recorded: bool = False):
        """The rule's check at the frame instant ``t`` (:mod:`ebvs_hybrid.hybrid.triggers`);
        ``recorded``: the ON sample at ``t`` is in the record already (the start)."""
        aut, sm, model = self.aut, self.sampler, arc.model
        k = int(round(t / self.T))
        obs = model.observe(t, q)
        s, Z = aut.measured_view(obs)
        if not sm.decide(k, s):
            sm.skipped(k)
            return d
        d = d.replace(mode=Mode.ON, t_entry=t)
        model.set_state(d)
        v = aut.on_twist(obs)
        if not recorded:
            arc.record(t, q, d)
        d = aut.plugin.enter(aut, aut.record_image(d, obs, v), t, False)
        if self.queue is not None:  # the command acts later: the flow holds the one acting now
            self.queue.push(k + self.latency.image_frames(s), v)
            d = d.replace(v_last=self.queue.acting(t / self.T))
        model.set_state(d)
        arc.record(t, q, d)
        w = q[len(obs.q) :] if aut.plant.rate_state else None  # y = [q; w]: the servo's rates in transit
        sm.imaged(aut, k, s, Z, v, obs.q, w)
        return d
