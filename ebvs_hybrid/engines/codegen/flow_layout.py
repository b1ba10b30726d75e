"""The flow kernel's vectors: the mode vector ``m`` and a step's *row* (what sits where).

:mod:`~ebvs_hybrid.engines.codegen.flow_kernel` traces its functions on these layouts and
:class:`~ebvs_hybrid.engines.continuous.compiled_model.CompiledModel` and the RK45 loop
(:mod:`~ebvs_hybrid.engines.continuous.rk45`) fill and read them; one definition for all.
The row's state and stages are sized by the state (``n`` joints, or ``2n`` with the
joint-velocity servo's rates, ``y = [q; w]``); everything else by the joints.

>>> lay = row_layout(7, 4)
>>> lay["y"], lay["K"], lay["f"]
(slice(0, 7, None), slice(7, 56, None), slice(49, 56, None))
>>> row_layout(7, 4, state=14)["K"]
slice(14, 112, None)
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "N_EXTRAS",
    "MODE_LAYOUT",
    "MODE_SIZE",
    "TIME_SLOTS",
    "mode_size",
    "target_slot",
    "noise_slot",
    "wake_offset",
    "dense_size",
    "ROW_PARTS",
    "row_layout",
]

N_EXTRAS = 6  # [convergence, FAULTS...]
# The mode vector m: selectors, the held twist, the path parameters, β, t_0, the retreat depth,
# the smoothing's switch time t_s and offset (zero outside ON and without smoothing).
MODE_LAYOUT = {
    "hold": 0,
    "pred": 1,
    "hold_base": 2,
    "vh": slice(3, 9),
    "pp": slice(9, 34),
    "beta": 34,
    "t0": 35,
    "zr": 36,
    "ts": 37,
    "vo": slice(38, 44),
}
MODE_SIZE = 44  # and after it the inputs of the flow a spec has (mode_size)


TIME_SLOTS = 7  # the inputs that vary with time: at the point's t, at the step's five stage times and its end


def _slots_at(spec) -> int:
    """Where the time-varying inputs start in the mode vector (after the flow's inputs)."""
    return (
        MODE_SIZE
        + (3 * spec.npts if spec.odometry else 0)
        + (6 * (spec.planned + 1) if spec.planned else 0)
        + (3 * spec.npts if spec.wake_px is not None else 0)
    )


def _slot_size(spec) -> int:
    """One slot's inputs: a moving target's plate pose (3), the frame's pixel noise (2N)."""
    return (3 if spec.target0 is not None else 0) + (2 * spec.npts if spec.noise else 0)


def mode_size(spec) -> int:
    """The length of the mode vector of ``spec``: :data:`MODE_SIZE`, then with the odometry
    flow ``3N`` (the estimated world points, ``X1..XN, Y1..YN, Z1..ZN``), with a planned path
    ``6(K + 1)`` (its waypoints ``δ_k`` row by row), with the wake guard ``3N`` (:func:`wake_offset`), then :data:`TIME_SLOTS` slots of what
    varies with time (:func:`target_slot`, :func:`noise_slot`)."""
    return _slots_at(spec) + TIME_SLOTS * _slot_size(spec)


def target_slot(spec, slot: int) -> slice:
    """Where the plate's pose ``(x, y, θ)`` of evaluation ``slot`` sits in the mode vector of a
    spec with a moving target: slot 0 the ``point`` function's time ``t``, slots 1..5 the
    step's stage times ``t + c_s h``, slot 6 its end ``t + h`` (written by the caller before
    each call, from :meth:`~ebvs_hybrid.model.moving_target.TargetMotion.planar`)."""
    at = _slots_at(spec) + _slot_size(spec) * slot
    return slice(at, at + 3)


def noise_slot(spec, slot: int) -> slice:
    """Where the pixel noise ``(u1..uN, v1..vN)`` of evaluation ``slot`` (as :func:`target_slot`)
    sits in the mode vector of a spec with pixel noise: the draw of the frame the evaluation's
    time falls in (:class:`~ebvs_hybrid.servo.uncertainty.FrameNoise`, written by the caller)."""
    at = _slots_at(spec) + _slot_size(spec) * slot + (3 if spec.target0 is not None else 0)
    return slice(at, at + 2 * spec.npts)


def wake_offset(spec) -> int:
    """Where the wake guard's believed world points ``ŵP`` (``X1..XN, Y1..YN, Z1..ZN``) start
    in the mode vector: the ``3N`` entries before the time slots (a spec with ``wake_px``)."""
    return _slots_at(spec) - 3 * spec.npts


def dense_size(spec) -> int:
    """The length of the flow kernel's ``dense_math`` input ``din`` (the joints' rows of the
    dense output only: the scan reads ``q(t)``)."""
    return 3 + 5 * spec.n + 2 * spec.npts + (3 if spec.target0 is not None else 0)


ROW_PARTS = ("y", "K", "uv", "Pc", "v", "s_ctrl", "ratio", "A", "guards", "extras", "ev")  # a row's order


def row_layout(n: int, N: int, state: int | None = None) -> dict:
    """Slices of a step's *row* (the step function's output, and its input ``prev``), in
    :data:`ROW_PARTS` order: the state ``y`` (``state`` long, default ``n``: the joints; ``2n``
    with the servo's rates), the stages ``K`` (7 × state, ``K_6 = ẏ(t_new)``), and at the step
    end the pixels ``uv``, points ``Pc``, twist ``v``, controller features ``s_ctrl``, the
    command's rate ratio ``ratio`` (1: :func:`~ebvs_hybrid.model.actuator.rate_ratio`, what
    the speed-limit metrics read), the scan's ``A`` (2N × n), the ``guards``, the ``extras``
    and the event values ``ev``."""
    ny = n if state is None else state
    size = {
        "y": ny,
        "K": 7 * ny,
        "uv": 2 * N,
        "Pc": 3 * N,
        "v": 6,
        "s_ctrl": 2 * N,
        "ratio": 1,
        "A": 2 * N * n,
        "guards": 2 * N,
        "extras": N_EXTRAS,
        "ev": 2 * N + N_EXTRAS,
    }
    out: dict[str, Any] = {}
    at = 0
    for name in ROW_PARTS:
        out[name] = slice(at, at + size[name])
        at += size[name]
    out["f"] = slice(out["K"].start + 6 * ny, out["K"].stop)
    out["size"] = at
    return out
