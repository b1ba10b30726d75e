"""The contract of a sampled-engine backend (:class:`FrameBackend`) and the values it fills each frame (:class:`FrameOutputs`).

The backends themselves and how one is chosen: :mod:`~ebvs_hybrid.engines.sampled.backends`."""

from __future__ import annotations

import numpy as np


class FrameOutputs:
    """A backend's values of one frame, arrays with one column per active run (the driver
    reads them; :meth:`FrameBackend.evaluate` fills them, in place for the columns it is
    asked to redo). See :class:`FrameBackend` for what each holds. The slots here are the
    values every backend stores alike; ``finite`` is each backend's own: a slot of
    :class:`ReferenceOutputs` (what :meth:`allocate` returns), a property reading the
    kernel's flags in :class:`~ebvs_hybrid.engines.sampled.compiled.KernelOutputs`."""

    __slots__ = ("uv", "Pc", "guards", "margins", "err", "v", "s_ctrl", "qn", "qdn", "meas", "ratio", "routine")
    uv: np.ndarray
    Pc: np.ndarray
    guards: np.ndarray
    margins: np.ndarray
    err: np.ndarray
    v: np.ndarray
    s_ctrl: np.ndarray
    qn: np.ndarray
    qdn: np.ndarray
    meas: np.ndarray
    ratio: np.ndarray
    routine: bool

    @classmethod
    def allocate(cls, A: int, n: int, npts: int) -> FrameOutputs:
        """Outputs of ``A`` runs (NaN until evaluated), as :class:`ReferenceOutputs`."""
        o = ReferenceOutputs()
        o.finite = np.ones(A, bool)
        o.uv, o.guards, o.s_ctrl, o.meas = (np.full((2 * npts, A), np.nan) for _ in range(4))
        o.Pc = np.full((3 * npts, A), np.nan)
        o.margins = np.full((5, A), np.nan)
        o.err, o.ratio = np.full(A, np.nan), np.full(A, np.nan)
        o.v = np.full((6, A), np.nan)
        o.qn, o.qdn = np.full((n, A), np.nan), np.full((n, A), np.nan)
        o.routine = False
        return o


class ReferenceOutputs(FrameOutputs):
    """:class:`FrameOutputs` with ``finite`` stored (the reference backend writes it per run)."""

    __slots__ = ("finite",)
    finite: np.ndarray


class FrameBackend:
    """The contract of a backend of the sampled engine.

    A backend is built for one automaton (scenario and strategy) and the discrete state of
    the runs it evaluates (``states``, a :class:`~ebvs_hybrid.engines.sampled.runs.RunStates`: arrays
    with one column per active run). It reads, for each run, never writing them:

    1. the joints ``q`` ``(n, A)`` at the frame's time ``t = kT``;
    2. the membership before the frame ``mem`` ``(2N, A)`` (0.0 / 1.0, slot ``2i + r``,
       feature ``i``, region ``r``: band, square);
    3. the mode (``mode``, and as the compiled kernel reads it the selectors ``sel``:
       hold, pred, hold_base, has_off);
    4. the held command ``vh`` ``(6, A)`` of OFF_HOLD (the last ON camera twist, or with
       ``hold_frame = "base"`` the flange twist in the base frame fixed at the switch);
    5. the prediction: the straight path's parameters ``pp`` ``(25, A)`` and ``α``
       ``alpha`` ``(1, A)`` of OFF_PREDICT (the reference backend reads the run's predictor
       object and start time instead), the odometry estimate, the smoothing offset;
    6. the retreat depth ``zr`` ``(1, A)``.

    :meth:`evaluate` returns a :class:`FrameOutputs`, for each run:

    1. ``finite`` ``(A,)`` booleans: the joints and the camera-frame points are finite (else
       the run ends as ``non_finite_state`` and nothing else is read); not a slot of
       :class:`FrameOutputs` but of its subclass for each backend (stored, or read from the
       compiled kernel's flags);
    2. ``uv`` ``(2N, A)`` the true image (``u1..uN, v1..vN``) and ``Pc`` ``(3N, A)`` the
       camera-frame points;
    3. ``guards`` ``(2N, A)`` the region guards of ``uv`` (:meth:`Regions.guards
       <ebvs_hybrid.hybrid.regions.Regions.guards>`, NaN-propagating; the driver applies
       ``Automaton.update_membership`` with its dead zone);
    4. ``margins`` ``(5, A)`` the fault margins in :data:`~ebvs_hybrid.hybrid.automaton.FAULTS`
       order, with the sign of ``Automaton.fault_margins`` (a margin the backend certifies
       positive may be any positive number);
    5. ``err`` ``(A,)`` ``‖s - s*‖∞`` of the true image (the convergence test);
    6. ``v`` ``(6, A)`` the flow's camera twist in the run's mode (``Automaton.command``) and
       ``s_ctrl`` ``(2N, A)`` the features it was computed from (NaN in OFF_HOLD), only for
       runs whose margins are all ≥ 0 (a backend built with ``full=False``, for a batch's
       metrics, may leave ``s_ctrl`` and, after the first frame, ``Pc`` unwritten);
    7. ``qn`` ``(n, A)`` the next joints ``q + T q̇``, ``q̇`` the rates the arm performs for
       ``v`` (``Plant.joint_rates``: damped least squares, saturated at the speed limits when
       the scenario's are on), and ``ratio`` ``(A,)`` the command's rate ratio
       ``maxᵢ |q̇_c,i| / q̇_max,i`` before saturation (``Plant.rate_ratio``; NaN without limits data);
       when the joint rate is a state (``states.qd``, ``Plant.rate_state``: a servo lag or the
       acceleration limit), ``qn = q + ∫ w`` and ``qdn`` the rates ``w`` at the next frame over
       the frame's held command (``Plant.servo_step``);
    8. ``meas`` ``(2N, A)`` the features as the controller measures them (what an ON frame's
       ``Automaton.record_image`` keeps);
    9. ``routine`` (bool): no run needs the driver this frame (every value finite, no
       membership change, no wish of the free detector to switch, no fault, not converged),
       exactly; a backend may always answer False.

    ``evaluate(t, cols)`` redoes the columns ``cols`` only (after their mode changed), the
    other columns of the outputs staying as they were. :meth:`resize` follows ``states``
    after runs left it. A backend never changes the discrete state: jumps (crossings, the
    detector, the dwell, the resets) are the driver's, through the automaton.

    The class declares what it covers (:meth:`why_not`); ``vector_resets`` says whether the
    driver may apply the resets of the switching runs over arrays (the covered cases) rather
    than by ``Automaton.enter`` run by run.
    """

    name = ""
    vector_resets = False

    @classmethod
    def why_not(cls, scenario, strategy) -> str | None:
        """None when the backend covers ``scenario`` with ``strategy``, else why not."""
        return None

    @classmethod
    def covers(cls, scenario, strategy) -> bool:
        return cls.why_not(scenario, strategy) is None

    def __init__(self, aut, states, full: bool = True):
        self.aut, self.states, self.full = aut, states, full

    def evaluate(self, t: float, cols=None) -> FrameOutputs:
        raise NotImplementedError

    def resize(self):
        """``states`` lost columns (runs that ended): follow it."""
