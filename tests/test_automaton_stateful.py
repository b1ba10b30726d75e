"""Stateful property tests of :class:`ebvs_hybrid.hybrid.automaton.Automaton` (issue 5).

A hypothesis ``RuleBasedStateMachine`` drives the automaton the way the engines do, but with
arbitrary inputs: it moves the features (new membership arrays, or new guard values through
the hysteresis), advances time (before, onto and past the end of a dwell lock), and records
images in ON. After every step it checks:

- only legal modes: ``ibvs`` never leaves ON; every other strategy only alternates ON and
  its own OFF mode (hold: OFF_HOLD, predict / predict-fov: OFF_PREDICT, odometry:
  OFF_ODOMETRY);
- every sign change of a membership is one logged crossing, in (feature, region) order,
  with its direction; the events (crossings that flip "some feature is in ON") alternate
  in / out, and their count's parity is the flip of that condition since the start;
- ``j`` rises by one per crossing (the crossings numbered consecutively), and by one for a
  switch without a crossing; nothing else moves it;
- a switch happens only when the detector is unlocked; unlocked, the mode is the
  detector's decision; a switch locks the detector for the minimum dwell;
- hold keeps the last ON command bit for bit while OFF_HOLD, whatever time and image;
- predict is continuous at entry: the predicted features at the path's start (the last
  image's time) are the last recorded real features, and the path starts at that time;
  odometry's estimate reproduces the last image at the last joint readings; a zero-length
  ON visit (no dwell) resumes the same prediction.
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, event, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, precondition, rule

from ebvs_hybrid import Mode, Strategy, load_scenario
from ebvs_hybrid.hybrid.automaton import Automaton
from ebvs_hybrid.hybrid.regions import REGION_NAMES, any_on

BASE = load_scenario("paper-5.1").replace(hold_frame="camera")  # the held command itself, bit for bit
T = BASE.frame_period
N = BASE.s_star.shape[1]


def _one_in(i: int) -> np.ndarray:
    m = np.zeros(2 * N, dtype=bool)
    m[i] = True
    return m.reshape(N, 2)


# Biased to what makes the detector switch: every feature OFF, or exactly one ON.
memberships = st.one_of(
    st.just(np.zeros((N, 2), dtype=bool)),
    st.integers(0, 2 * N - 1).map(_one_in),
    st.lists(st.booleans(), min_size=2 * N, max_size=2 * N).map(lambda b: np.array(b).reshape(N, 2)),
)
guard_values = st.one_of(
    st.floats(-80, 80, allow_nan=False),
    st.sampled_from([0.0, -0.0, 1e-12, -1e-12, 2.0, -2.0, 60.0, -60.0]),  # boundaries and ±h/2 (h = 4)
)
guard_arrays = st.one_of(
    st.lists(guard_values, min_size=2 * N, max_size=2 * N).map(lambda g: np.array(g).reshape(N, 2)),
    st.lists(st.floats(-80, 3, allow_nan=False), min_size=2 * N, max_size=2 * N).map(
        lambda g: np.array(g).reshape(N, 2)
    ),
)


class AutomatonMachine(RuleBasedStateMachine):
    @initialize(
        strategy=st.sampled_from([s.value for s in Strategy]),
        dwell=st.sampled_from([0.0, T, 2.5 * T]),
        hysteresis=st.sampled_from([0.0, 4.0]),
    )
    def start(self, strategy, dwell, hysteresis):
        self.sc = BASE.replace(min_dwell=dwell, hysteresis_px=hysteresis)
        self.aut = Automaton(self.sc, strategy)
        self.rng = np.random.default_rng(0)
        self.t = 0.0
        obs = self.aut.plant.observe(self.sc.q0, self.t)
        self.d = self.aut.initial_state(obs)
        self.member0 = self.d.member.copy()
        self.logged = []
        self.expected_crossings = 0
        self.modes = [self.d.mode]
        # The first iteration is ON and processes the first image, as both engines do.
        self._record(obs)

    # ------------------------------------------------------------------------- helpers
    def _record(self, obs):
        v = self.aut.twist(self.d, self.t, obs)
        self.d = self.aut.record_image(self.d, obs, v)
        self.v_image = np.array(v, dtype=float)
        self.uv_image = obs.uv.copy()
        self.q_image = np.array(obs.q, dtype=float)
        self.t_image = self.t

    def _observe(self):
        q = self.sc.q0 + np.radians(self.rng.normal(0.0, 1.0, self.sc.q0.shape))
        return self.aut.plant.observe(q, self.t)

    def _jump(self, member):
        before = self.d
        locked = self.aut.locked(before, self.t)
        after, logged = self.aut.jump(before, self.t, member)
        changed = [(int(i), int(k)) for i, k in np.argwhere(before.member != member)]
        # one crossing per changed membership, in (feature, region) order, numbered by j
        assert [(c.feature - 1, REGION_NAMES.index(c.region)) for c in logged] == changed
        assert all(c.direction == ("in" if member[i, k] else "out") for c, (i, k) in zip(logged, changed))
        assert [c.j for c in logged] == list(range(before.j + 1, before.j + 1 + len(logged)))
        assert all(c.t == self.t for c in logged)
        switched = after.mode is not before.mode
        assert after.j - before.j == len(logged) + (1 if switched and not logged else 0)
        # the detector: locked, it keeps the mode; unlocked, the mode is its decision
        if locked:
            assert not switched
        else:
            assert after.mode is self.aut.target_mode(member)
        if switched:
            event(f"{self.aut.strategy.value}: {before.mode.value} -> {after.mode.value}")
            assert after.locked_until == self.t + self.sc.dwell
            assert after.t_entry == self.t
            self._check_entry(before, after)
        else:
            assert after.locked_until == before.locked_until
        assert np.array_equal(after.member, member)
        self.expected_crossings += len(changed)
        self.logged.extend(logged)
        self.d = after
        self.modes.append(after.mode)

    def _check_entry(self, before, after):
        aut = self.aut
        if after.mode is Mode.OFF_PREDICT:
            resumed = before.t_entry == self.t and before.j > 0
            if resumed and before.predictor is not None:
                assert after.predictor is before.predictor  # a zero-length ON visit changes nothing
                return
            # continuous at entry: the path starts at the last image, at its time
            assert after.pred_t0 == self.t_image
            start = aut.camera_model.project(after.predictor.points(0.0))
            np.testing.assert_allclose(start, self.uv_image, atol=1e-6)
        if after.mode is Mode.OFF_ODOMETRY:
            obs = aut.plant.observe(self.q_image, self.t)
            s, _ = aut.controller_view(after, self.t, obs)
            np.testing.assert_allclose(s, self.uv_image, atol=1e-6)

    # --------------------------------------------------------------------------- rules
    @rule(member=memberships)
    def move_features(self, member):
        """The features jump to new regions (any membership array)."""
        self._jump(member)

    @rule(guards=guard_arrays)
    def new_guard_values(self, guards):
        """A new guard sample, through the hysteresis."""
        member = self.aut.update_membership(self.d.member, guards)
        h = 0.5 * self.sc.hysteresis_px
        # a Schmitt trigger: inside stays inside above -h/2, outside enters only above +h/2
        assert np.array_equal(member, np.where(self.d.member, guards > -h, guards > h))
        self._jump(member)

    @rule(step=st.sampled_from(["to_lock_end", "before_lock_end", "frame", "half_frame", "zero", "long"]))
    def advance_time(self, step):
        """Time passes (never backwards); the detector decides when its lock is over."""
        lock_end = self.d.locked_until
        if step == "to_lock_end" and lock_end > self.t:
            self.t = lock_end
        elif step == "before_lock_end" and lock_end > self.t:
            self.t = self.t + 0.5 * (lock_end - self.t)
        else:
            self.t += {"frame": T, "half_frame": T / 2, "zero": 0.0, "long": 7 * T}.get(step, 0.0)
        self._jump(self.d.member.copy())  # the end of a lock is a jump without a crossing

    @precondition(lambda self: self.d.mode is Mode.ON)
    @rule()
    def record_image(self):
        """An image processed in ON: it gives the command that hold will keep."""
        self._record(self._observe())

    # ----------------------------------------------------------------------- invariants
    @invariant()
    def legal_modes(self):
        off = self.aut.off_mode
        allowed = {Mode.ON} if off is None else {Mode.ON, off}
        assert set(self.modes) <= allowed
        if self.aut.strategy is Strategy.IBVS:
            assert self.d.mode is Mode.ON

    @invariant()
    def crossings_and_events_match_membership(self):
        assert len(self.logged) == self.expected_crossings
        events = [c for c in self.logged if c.event]
        assert (len(events) % 2 == 1) == (any_on(self.member0) != any_on(self.d.member))
        first = "out" if any_on(self.member0) else "in"
        expected = [first if k % 2 == 0 else ("in" if first == "out" else "out") for k in range(len(events))]
        assert [c.direction for c in events] == expected
        assert self.d.j >= len(self.logged)

    @invariant()
    def hold_keeps_the_command_bit_for_bit(self):
        if self.d.mode is Mode.OFF_HOLD:
            for obs in (self._observe(), self.aut.plant.observe(self.sc.q_star, self.t + 1.0)):
                v = self.aut.twist(self.d, self.t + 0.123, obs)
                assert v.tobytes() == self.v_image.tobytes()


AutomatonMachine.TestCase.settings = settings(
    max_examples=40, stateful_step_count=30, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
test_automaton_state_machine = AutomatonMachine.TestCase
