"""The IBVS control law (seed eq. 1 and eq. 6) and the choice of interaction matrix.

``v_c = -k L̂⁺ (s - s*)`` with ``v_c = [v; ω]`` the camera twist in the camera frame (m/s,
rad/s) and ``k`` a continuous-time gain in 1/s.

**Gain mapping.** The seed's ``λ = 0.1`` is per iteration: each frame the error shrinks by
about ``λ``. With a frame period ``T`` and the twist held for the whole frame, that is the
continuous-time gain ``k = λ / T``; both engines use ``k`` (the continuous engine as the rate
of ``ė = -k e``, the sampled one as ``e⁺ ≈ (1 - kT) e = (1 - λ) e``).

Example
-------
>>> import numpy as np
>>> from ebvs_hybrid.model.camera import PinholeCamera
>>> cam = PinholeCamera(550, 550, 320, 240, 640, 480)
>>> s_star = np.array([[250.0, 390, 390, 250], [170, 170, 310, 310]])
>>> law = IBVSLaw(cam, s_star, np.full(4, 0.5), gain=2.5)
>>> np.allclose(law.twist(s_star, np.full(4, 0.5)), 0)
True
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.jit.ops import NUMPY
from ebvs_hybrid.model.camera import PinholeCamera

__all__ = [
    "Interaction",
    "IBVSLaw",
    "AdaptiveGain",
    "adaptive_gain",
    "error_inf",
    "law_gain",
    "ibvs_twist",
    "interaction_hat",
]


def ibvs_twist(ops, interaction, L, e, k, L_star, L_star_pinv):
    """The IBVS law ``v_c = -k L̂⁺ e`` (seed eq. 1; eq. 6 on predicted features), the one
    definition of every engine: ``L̂`` is ``L`` (``current``: the interaction matrix of the
    features the law uses), ``L*`` (``desired``: its pseudo-inverse ``L_star_pinv``
    precomputed; ``L`` is not read) or ``½ (L + L*)`` (``mean``). ``L̂⁺ e`` is ``ops.lstsq``.
    Returns ``(v_c, certified)``.

    >>> import numpy as np
    >>> v, ok = ibvs_twist(NUMPY, "current", np.eye(6), np.ones(6), 2.0, None, None)
    >>> v.tolist(), ok
    ([-2.0, -2.0, -2.0, -2.0, -2.0, -2.0], True)
    """
    if str(getattr(interaction, "value", interaction)) == "desired":
        return ops.scale(-k, ops.matvec(L_star_pinv, e)), True
    x, ok = ops.lstsq(interaction_hat(ops, interaction, L, L_star), e)
    return ops.scale(-k, x), ok


def adaptive_gain(ops, k0, k_inf, slope0, x):
    """The adaptive gain (ViSP's ``vpAdaptiveGain``), the one definition of every engine::

        k(x) = (k0 - k∞) exp(-k'0 x / (k0 - k∞)) + k∞,   x = ‖s - s*‖∞ (px)

    >>> adaptive_gain(NUMPY, 4.0, 1.0, 0.1, 0.0)
    4.0
    """
    a = k0 - k_inf
    return a * ops.exp(-slope0 * x / a) + k_inf


def error_inf(ops, e):
    """``‖e‖∞ = max_i |e_i|`` of a list of scalars (exact: no rounding in ``|·|`` or ``max``).

    >>> float(error_inf(NUMPY, [1.0, -3.0, 2.0]))
    3.0
    """
    acc = ops.fabs(e[0])
    for x in e[1:]:
        acc = ops.fmax(acc, ops.fabs(x))
    return acc


def law_gain(ops, gain, adaptive, e):
    """The law's gain on the error ``e`` it works on: the constant ``gain`` (``adaptive`` None:
    a Python float, so a kernel's graph is today's), else :func:`adaptive_gain` of ``‖e‖∞``
    with ``adaptive = (k0, k∞, k'0)``.

    >>> law_gain(NUMPY, 2.5, None, [1.0]), law_gain(NUMPY, 2.5, (4.0, 1.0, 0.1), [0.0, -0.0])
    (2.5, 4.0)
    """
    if adaptive is None:
        return gain
    return adaptive_gain(ops, *adaptive, error_inf(ops, e))


def smoothed_twist(ops, mu, tau, v, v_offset):
    """The command in ON with switch smoothing (ViSP's ``computeControlLaw(t)``), the one
    definition of every engine: ``v + exp(-μ τ) v_offset``, ``τ = t - t_s`` the time since the
    OFF→ON switch and ``v_offset = v_OFF(t_s) - v_ON(t_s)`` its velocity jump (a list of six
    scalars for the kernels, an array for the reference).

    >>> smoothed_twist(NUMPY, 2.0, 0.0, np.zeros(6), np.ones(6)).tolist()
    [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    """
    c = ops.exp(-mu * tau)
    if isinstance(v, np.ndarray):
        return v + c * np.asarray(v_offset, dtype=float)
    return [v[a] + c * v_offset[a] for a in range(len(v))]


def interaction_hat(ops, interaction, L, L_star):
    """``L̂`` for the :class:`Interaction` choice (Chaumette & Hutchinson 2006, §IV): ``L``
    (``current``), ``L*`` (``desired``) or ``½ (L + L*)`` (``mean``)."""
    interaction = str(getattr(interaction, "value", interaction))
    if interaction == "desired":
        return L_star
    return L if interaction == "current" else ops.mean(L, L_star)


class HoldFrame(str, Enum):
    """What OFF_HOLD keeps constant (seed §3: "maintain the last velocity").

    ``camera``: the last ON camera twist ``v_c`` in the camera frame, so the camera screws
    about its own axes while blind. ``base``: the flange twist ``[v_e; ω]`` in the robot
    base frame that the last ON command asked for, so the flange moves on a straight line at
    constant velocity (the seed's Fig. 8-9 show the end-effector velocity constant in every
    OFF span, and Fig. 6 a path of straight pieces).
    """

    CAMERA = "camera"
    BASE = "base"


class Interaction(str, Enum):
    """Which features and depths ``L̂`` is built from (Chaumette & Hutchinson 2006, §IV)."""

    CURRENT = "current"  # L(s, Z): the current (or predicted) features and depths
    DESIRED = "desired"  # L(s*, Z*): constant
    MEAN = "mean"  # ½ (L(s, Z) + L(s*, Z*))


@dataclass(frozen=True)
class AdaptiveGain:
    """A gain that grows as the error shrinks (ViSP's ``vpAdaptiveGain``), in 1/s::

        k(x) = (k0 - k∞) exp(-k'0 x / (k0 - k∞)) + k∞,   x = ‖s - s*‖∞ (px)

    ``k0`` near the goal, ``k∞`` far from it, ``k'0`` the slope at ``x = 0``. It keeps the
    velocity small at a switch far from the goal and the convergence fast near it.

    >>> g = AdaptiveGain(k0=4.0, k_inf=1.0, slope0=0.1)
    >>> g(0.0), round(g(1e6), 6)
    (4.0, 1.0)
    """

    k0: float
    k_inf: float
    slope0: float

    def __post_init__(self):
        if not (np.isfinite(self.k0) and np.isfinite(self.k_inf) and self.k0 > self.k_inf > 0):
            raise ModelError("switching.adaptive_gain", (self.k0, self.k_inf), "lambda_0 > lambda_inf > 0")
        if not (np.isfinite(self.slope0) and self.slope0 > 0):
            raise ModelError("switching.adaptive_gain.slope_0", self.slope0, "a slope > 0")

    def __call__(self, x: float) -> float:
        return float(adaptive_gain(NUMPY, self.k0, self.k_inf, self.slope0, float(x)))

    @property
    def constants(self) -> tuple:
        """``(k0, k∞, k'0)`` as Python floats (the compiled kernels' spec)."""
        return (float(self.k0), float(self.k_inf), float(self.slope0))


_L_STAR: dict = {}


def _desired_interaction(camera, s_star, Z_star):
    """``(L(s*, Z*), pinv(L(s*, Z*)))``, computed once per camera and goal (read-only arrays
    shared by the laws that have them)."""
    s_star, Z_star = np.asarray(s_star, dtype=float), np.asarray(Z_star, dtype=float)
    key = (camera, s_star.shape, s_star.tobytes(), Z_star.shape, Z_star.tobytes())
    hit = _L_STAR.get(key)
    if hit is None:
        L_star = camera.interaction_matrix(s_star, Z_star)
        hit = (L_star, np.linalg.pinv(L_star))
        for a in hit:
            a.setflags(write=False)
        if len(_L_STAR) >= 64:
            _L_STAR.clear()
        _L_STAR[key] = hit
    return hit


@dataclass(frozen=True)
class IBVSLaw:
    """Proportional IBVS on N image points: ``v_c = -k L̂⁺ (s - s*)`` (seed eq. 1)."""

    camera: PinholeCamera
    s_star: np.ndarray  # (2, N) pixels
    Z_star: np.ndarray  # (N,) metres, depths at the desired pose
    gain: float  # k, 1/s
    interaction: Interaction = Interaction.CURRENT
    adaptive: AdaptiveGain | None = None  # when set, k = adaptive(‖e‖∞) replaces gain
    _L_star: np.ndarray = field(init=False, repr=False, compare=False)
    _L_star_pinv: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        L_star, L_star_pinv = _desired_interaction(self.camera, self.s_star, self.Z_star)
        object.__setattr__(self, "_L_star", L_star)
        object.__setattr__(self, "_L_star_pinv", L_star_pinv)
        object.__setattr__(self, "interaction", Interaction(self.interaction))

    @property
    def desired_interaction(self) -> tuple:
        """``(L(s*, Z*), pinv(L(s*, Z*)))`` (read-only arrays)."""
        return self._L_star, self._L_star_pinv

    def error(self, s: np.ndarray) -> np.ndarray:
        """``e = s - s*`` stacked ``[u1, v1, u2, v2, …]`` (pixels)."""
        return (np.asarray(s) - self.s_star).T.reshape(-1)

    def L_hat_pinv(self, s: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """``L̂⁺`` (6, 2N) for the configured :class:`Interaction`."""
        if self.interaction is Interaction.DESIRED:
            return self._L_star_pinv
        return np.linalg.pinv(
            interaction_hat(NUMPY, self.interaction, self.camera.interaction_matrix(s, Z), self._L_star)
        )

    def twist(self, s: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """The camera twist ``v_c`` (6,) in the camera frame for features ``s`` (2, N) at
        depths ``Z`` (N,) (:func:`ibvs_twist`)."""
        e = self.error(s)
        k = law_gain(NUMPY, self.gain, None if self.adaptive is None else self.adaptive.constants, e)
        L = None if self.interaction is Interaction.DESIRED else self.camera.interaction_matrix(s, Z)
        return ibvs_twist(NUMPY, self.interaction, L, e, k, self._L_star, self._L_star_pinv)[0]
