"""Coverage by construction: every scenario field, moved off its value, runs alike on the
compiled and the reference backends of both engines (no whitelist of fields decides it).

``why_not`` of each engine names only what its kernel cannot model (a plug-in's own flow, a
robot whose joints are not its DH rows; on the continuous engine an event camera, which the
engine refuses on every backend). Everything else is the kernel spec's constants, read from
the scenario, its time-varying inputs, or the drivers'. This file guards that against drift without a list of handled fields: it takes
every init field of :class:`~ebvs_hybrid.scenario.definition.Scenario` (``dataclasses.fields``:
a new field is in it the day it is added), gives it another valid value (the scalar ones from
their :data:`~ebvs_hybrid.scenario.fields.FIELDS` spec, the others from :func:`_other`, which a
new non-scalar field must join) and checks:

- on the sampled engine, field by field: the compiled run equals the reference run, and
  either both differ from the unchanged scenario's or neither does (a field the dynamics never
  read, the run unchanged);
- on the continuous engine (whose kernels cost more to trace), every field at once, with
  strategies that read them all: the compiled run equals the reference run, which differs
  from the unchanged one; what the engine refuses on every backend is refused on both.

The kernels are traced afresh for the VM (``EBVS_JIT=0``: no C compile), the runs short.
"""

from __future__ import annotations

import dataclasses
import enum

import numpy as np
import pytest
from arcs import assert_same_model

import ebvs_hybrid
from ebvs_hybrid.engines.continuous.backends import why_not as continuous_why_not
from ebvs_hybrid.engines.sampled.compiled import CompiledBackend
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.hybrid.automaton import Automaton
from ebvs_hybrid.model.sensor import SensorModel
from ebvs_hybrid.scenario.definition import Scenario
from ebvs_hybrid.scenario.fields import FIELD
from ebvs_hybrid.servo.uncertainty import Uncertainty

# One worker runs the file: the unperturbed sampled runs (_SAMPLED_BASE) are made once.
pytestmark = pytest.mark.xdist_group("test_coverage_fields")

BASE = "paper-5.1"
T_MAX = 0.8  # the first band crossing is at ~0.1 s; OFF and back before 0.8 s
STRATEGIES = ("hold", "predict", "self-triggered", "periodic")  # the OFF flows, and the trigger rules' fields


def _other(sc):
    """Another valid value of each non-scalar field (a new one must be added here)."""
    cam = sc.camera
    eMc = sc.eMc.copy()
    eMc[2, 3] += 0.005
    dh = np.asarray(sc.robot.dh, dtype=float).copy()
    dh[2, 1] += 0.002  # a link 2 mm longer
    return {
        "name": "renamed",
        "robot": dataclasses.replace(sc.robot, dh=dh, _cache={}),
        "camera": dataclasses.replace(cam, fx=cam.fx * 1.02, cx=cam.cx + 3.0),
        "eMc": eMc,
        "s_star": sc.s_star + np.array([[2.0], [-1.0]]),
        "Z_star": sc.Z_star * 1.05,
        "q_star": sc.q_star + 0.01,
        "q0": sc.q0 + 0.01,
        "description": "another description",
        "strategy": "hold" if sc.strategy != "hold" else "predict",
        "engine": "sampled" if sc.engine != "sampled" else "continuous",
        "uncertainty": Uncertainty(
            focal_error=0.03,
            depth_error=0.1,
            emc_translation_error_m=(0.002, 0.0, 0.0),
            emc_rpy_error_deg=(0.0, 0.5, 0.0),
            pixel_noise_px=0.3,
        ),
        "sensor": SensorModel(kind="event-camera"),
        "adaptive_gain": (0.3, 0.08, 0.004),
        "target_motion_spec": {"push_time_s": 0.005, "push_velocity_mps": [0.0, 0.3]},
        "specs": (("stays", "always (t >= 0)"),),
    }


def _scalar(spec, sc):
    """Another value of a scalar field that the scenario accepts, or None."""
    base = getattr(sc, spec.attr)
    if spec.kind is bool:
        candidates = [not base]
    elif isinstance(spec.kind, type) and issubclass(spec.kind, enum.Enum):
        candidates = [m for m in reversed(spec.kind) if m != base]  # the last: "mean" reads the depths
    elif base is None or base == 0:
        candidates = [0.02, 1.0, 0.5 * spec.bounds(sc)[1] if spec.bounds(sc)[1] else 0.1]
    else:
        candidates = [base * 1.5, base * 0.75]
    for x in candidates:
        x = spec.kind(x) if spec.kind is int else x
        try:
            sc.replace(**{spec.attr: x})
        except ModelError:
            continue
        return x
    return None


def changes(sc) -> dict:
    """Every init field of the scenario with another valid value."""
    other = _other(sc)
    out = {}
    for f in dataclasses.fields(Scenario):
        if not f.init or f.name == "t_max":  # t_max: the runs are cut short anyway
            continue
        if f.name in FIELD:
            value = _scalar(FIELD[f.name], sc)
            assert value is not None, f"no other valid value for {f.name}"
        else:
            assert f.name in other, f"a new scenario field {f.name!r}: give it a value in OTHER"
            value = other[f.name]
        out[f.name] = value
    return out


def _summary(r):
    return r.outcome, [(c.feature, c.region, c.direction, c.event) for c in r.crossings]


def _fingerprint(r):
    return np.concatenate([np.ravel(r.q[-1]), np.ravel(r.features[-1]), [r.t_final]])


def _same(a, b) -> bool:
    return _summary(a) == _summary(b) and np.allclose(_fingerprint(a), _fingerprint(b), rtol=0, atol=1e-12)


@pytest.fixture
def fresh(monkeypatch, tmp_path):
    monkeypatch.setenv("EBVS_JIT", "0")
    monkeypatch.setenv("EBVS_KERNEL_CACHE", str(tmp_path))


def test_every_field_has_another_value():
    sc = ebvs_hybrid.load_scenario(BASE)
    assert set(changes(sc)) == {f.name for f in dataclasses.fields(Scenario) if f.init} - {"t_max"}


_SAMPLED_BASE: dict = {}


@pytest.mark.parametrize("field", sorted(changes(ebvs_hybrid.load_scenario(BASE))))
def test_every_field_on_the_sampled_engine(field, fresh):
    base = ebvs_hybrid.load_scenario(BASE).replace(t_max=T_MAX)
    sc = base.replace(**{field: changes(base)[field]})
    assert CompiledBackend.why_not(sc, "hold") is None
    for st in STRATEGIES:
        for b in ("reference", "compiled"):
            if (st, b) not in _SAMPLED_BASE:
                _SAMPLED_BASE[st, b] = ebvs_hybrid.simulate(base, strategy=st, engine="sampled", backend=b)
        ref = ebvs_hybrid.simulate(sc, strategy=st, engine="sampled", backend="reference")
        fast = ebvs_hybrid.simulate(sc, strategy=st, engine="sampled", backend="compiled")
        assert _summary(ref) == _summary(fast), (st, _summary(ref), _summary(fast))
        np.testing.assert_allclose(_fingerprint(ref), _fingerprint(fast), rtol=0, atol=1e-8, err_msg=st)
        unchanged = _same(ref, _SAMPLED_BASE[st, "reference"])
        assert unchanged == _same(fast, _SAMPLED_BASE[st, "compiled"]), (
            st,
            "one backend reads the field, the other not",
        )


def _refused(sc, st) -> bool:
    """Whether the continuous engine refuses ``sc`` with ``st`` on the reference (a short run)."""
    try:
        probe = sc.replace(t_max=0.05)
    except ModelError:  # a bound on t_max (max_step, min_dwell)
        probe = sc
    try:
        ebvs_hybrid.simulate(probe, strategy=st, engine="continuous", backend="reference")
    except ModelError:
        return True
    return False


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_every_field_at_once_on_the_continuous_engine(strategy, fresh):
    base = ebvs_hybrid.load_scenario(BASE).replace(t_max=T_MAX)
    every = changes(base)
    # What the continuous engine runs on no backend (an event camera; a delay but for the
    # trigger rules' held commands) is refused on both.
    # What the compiled model declines (why_not's reason) runs on the reference model under
    # auto and is an error under backend="compiled"; today nothing (the joint-velocity servo,
    # issue 20, is the flow kernel's since), pinned so that a field the kernel drops says so.
    kept, declined = dict(every), set()
    for name, value in every.items():
        one = base.replace(**{name: value})
        if _refused(one, strategy) or continuous_why_not(one, strategy) is not None:
            with pytest.raises(ModelError):
                ebvs_hybrid.simulate(one, strategy=strategy, engine="continuous", backend="compiled")
            kept.pop(name)
            declined |= set() if _refused(one, strategy) else {name}
    assert declined == set(), declined  # acceleration alone (lag_s = 0) is refused on both
    # The servo's lag on top of every other field makes the RK45 step control rounding-
    # sensitive (the reference itself, started one ulp away, takes 489 samples instead of 476
    # and moves min_border_margin_px by 9e-4, final_error_px by 1.8e-6): its coverage is the
    # pin above, its arc is held to the reference's on its own (tests/test_continuous_backends.py,
    # tests/test_actuator.py).
    kept.pop("lag_s")
    sc = base.replace(**kept)
    assert continuous_why_not(sc, strategy) is None
    ref = ebvs_hybrid.simulate(sc, strategy=strategy, engine="continuous", backend="reference")
    fast = ebvs_hybrid.simulate(sc, strategy=strategy, engine="continuous", backend="compiled")
    assert not _same(ref, ebvs_hybrid.simulate(base, strategy=strategy, engine="continuous", backend="reference"))
    assert_same_model(ref, fast, sc, Automaton(sc, strategy))
