"""The command line's arguments read into a scenario: numbers, flags, ranges from the scenario's declared fields.

Every bad value raises :class:`~ebvs_hybrid.errors.ModelError` naming the flag, the value and the range."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ebvs_hybrid.errors import EbvsError, ModelError
from ebvs_hybrid.model.actuator import Saturation
from ebvs_hybrid.scenario.fields import FIELD


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump) and exit status 2."""

    def error(self, message):
        raise EbvsError(f"{message} (see '{self.prog} --help')")


def out_dir(value: str | None) -> Path | None:
    if value is None:
        return None
    if not value.strip():
        raise ModelError("--out", value, "a directory path (not empty)")
    p = Path(value)
    if p.exists() and not p.is_dir():
        raise ModelError("--out", value, "a directory (it exists and is a file)")
    return p


def parse_number(flag: str, text: str | None, lo: float, hi: float) -> float | None:
    """A finite number from the command line, or a one-line error naming the flag."""
    if text is None:
        return None
    try:
        val = float(text)
    except ValueError:
        raise ModelError(flag, text, f"a number in [{lo:g}, {hi:g}]") from None
    if not (np.isfinite(val) and lo <= val <= hi):
        raise ModelError(flag, text, f"a number in [{lo:g}, {hi:g}]")
    return val


def field_flag(flag: str, text: str | None, attr: str, sc):
    """A scenario field given on the command line: the range is the field's own
    (:data:`~ebvs_hybrid.scenario.fields.FIELD`), evaluated on the scenario it changes; an
    error names the flag."""
    if text is None:
        return None
    spec = FIELD[attr]
    try:
        return spec.check(int(text, 10) if spec.kind is int else float(text), sc)
    except (ValueError, OverflowError):  # ModelError is a ValueError
        raise ModelError(flag, text, spec.allowed(sc)) from None


def add_uncertainty_arguments(p):
    """Noise, calibration-error and switching flags (see :mod:`ebvs_hybrid.servo.uncertainty`)."""
    g = p.add_argument_group("noise and calibration errors of the controller")
    g.add_argument("--pixel-noise", default=None, metavar="SIGMA", help="feature noise per processed image (px)")
    g.add_argument("--noise-seed", default=None, metavar="N", help="seed of the pixel noise")
    g.add_argument("--focal-error", default=None, metavar="REL", help="relative error of the controller's focal length")
    g.add_argument("--depth-error", default=None, metavar="REL", help="relative error of the controller's depths")
    g.add_argument("--emc-translation-error", default=None, metavar="X,Y,Z", help="hand-eye translation error (m)")
    g.add_argument("--emc-rotation-error", default=None, metavar="R,P,Y", help="hand-eye rotation error (deg)")
    g.add_argument(
        "--smooth-mu", default=None, metavar="MU", help="remove the velocity jump at OFF->ON with exp(-MU t) (1/s)"
    )


def add_trigger_arguments(p):
    """The trigger rules' parameters (:mod:`ebvs_hybrid.hybrid.triggers`)."""
    g = p.add_argument_group("trigger rules (strategies periodic, threshold, self-triggered)")
    g.add_argument(
        "--image-every", default=None, metavar="M", help="periodic: IBVS on every M-th frame (default 4; 1: ibvs)"
    )
    g.add_argument(
        "--sigma", default=None, metavar="S", help="threshold, self-triggered: |s - s_k| >= S |s - s*| (default 0.5)"
    )
    g.add_argument(
        "--trigger-safety", default=None, metavar="RHO", help="self-triggered: safety factor on the speed bound (1.25)"
    )
    g = p.add_argument_group("delay and processing time (ebvs_hybrid/servo/latency.py)")
    g.add_argument(
        "--delay", default=None, metavar="S", help="a command from an image at t acts from t + S (default 0)"
    )
    g.add_argument("--processing", default=None, metavar="S", help="processing time per image, added to the delay")


def add_actuator_arguments(p):
    """The arm's actuator flags (:mod:`ebvs_hybrid.model.actuator`)."""
    g = p.add_argument_group("the arm's actuators (the robot file's qd_max_deg_s)")
    g.add_argument(
        "--no-limits",
        action="store_true",
        help="the ideal arm: joint rates not saturated at the speed limits (default: the scenario's [actuator])",
    )
    g.add_argument(
        "--saturation",
        default=None,
        choices=[x.value for x in Saturation],
        help="scale the whole joint-rate vector (direction kept) or clip each joint; default: the scenario's",
    )
    g.add_argument(
        "--lag",
        default=None,
        metavar="S",
        help="the joint-velocity servo's first-order lag τ in s (0: none); default: the scenario's actuator.lag_s",
    )
    g.add_argument(
        "--acceleration",
        action="store_true",
        help="clip the joint accelerations at the robot's qdd_max_deg_s2 (assumed figures; default: the scenario's)",
    )


def _triple(flag: str, text: str | None, lim: float):
    if text is None:
        return None
    parts = text.split(",")
    vals = [parse_number(flag, p, -lim, lim) for p in parts] if len(parts) == 3 else None
    if vals is None:
        raise ModelError(flag, text, f"three comma-separated numbers in [{-lim:g}, {lim:g}]")
    return tuple(vals)


def scenario_from_args(a):
    """The scenario named on the command line with the hybrid overrides applied (each value
    is validated again by the scenario itself)."""
    from ebvs_hybrid.scenario.definition import load_scenario

    sc = load_scenario(a.scenario)
    changes = {}
    for flag, attr in (
        ("--min-dwell", "min_dwell"),
        ("--hysteresis", "hysteresis_px"),
        ("--smooth-mu", "smooth_mu"),
        ("--image-every", "image_every"),
        ("--sigma", "sigma"),
        ("--trigger-safety", "trigger_safety"),
        ("--delay", "delay_s"),
        ("--processing", "processing_s"),
        ("--lag", "lag_s"),
    ):
        val = field_flag(flag, getattr(a, flag[2:].replace("-", "_"), None), attr, sc)
        if val is not None:
            changes[attr] = val
    if getattr(a, "no_limits", False):
        changes["limits"] = False
    if getattr(a, "acceleration", False):
        changes["acceleration"] = True
    for key in ("hold_frame", "prediction_path", "saturation"):
        if getattr(a, key, None) is not None:
            changes[key] = getattr(a, key)
    if getattr(a, "sensor", None) is not None:
        import dataclasses

        changes["sensor"] = dataclasses.replace(sc.sensor, kind=a.sensor)
    unc = {}
    for flag, key, lo, hi in (
        ("--pixel-noise", "pixel_noise_px", 0.0, 50.0),
        ("--focal-error", "focal_error", -0.49, 0.49),
        ("--depth-error", "depth_error", -0.89, 8.9),
    ):
        val = parse_number(flag, getattr(a, flag[2:].replace("-", "_"), None), lo, hi)
        if val is not None:
            unc[key] = val
    if getattr(a, "noise_seed", None) is not None:  # an integer read as one: float() would merge seeds above 2**53
        unc["noise_seed"] = int_arg("--noise-seed", a.noise_seed.strip(), 0, 2**64 - 1)
    for flag, key, lim in (
        ("--emc-translation-error", "emc_translation_error_m", 0.5),
        ("--emc-rotation-error", "emc_rpy_error_deg", 45.0),
    ):
        val = _triple(flag, getattr(a, flag[2:].replace("-", "_"), None), lim)
        if val is not None:
            unc[key] = val
    if unc:
        import dataclasses

        changes["uncertainty"] = dataclasses.replace(sc.uncertainty, **unc)
    return sc.replace(**changes) if changes else sc


BACKEND_CHOICES = ("auto", "compiled", "vm", "reference")


BACKEND_HELP = (
    "what computes the numbers: auto (default: the fastest that covers the run), compiled, reference; "
    "vm (the sampled engine's compiled kernel run by numpy)"
)


SCENARIO_ENGINE_HELP = (
    'default: the scenario\'s engine (continuous, the hybrid arc, unless its file says engine = "sampled", '
    "as a start written by ebvs falsify on the sampled engine does)"
)


QUIET_HELP = "no progress on stderr (else a bar on a terminal, a line every few seconds elsewhere)"


def add_quiet(s) -> None:
    """``--quiet``: the commands that show progress (:mod:`ebvs_hybrid.progress`)."""
    s.add_argument("--quiet", action="store_true", help=QUIET_HELP)


def progress(a) -> bool:
    """Progress on stderr (:func:`ebvs_hybrid.progress.bar`) unless ``--quiet``."""
    return not a.quiet


def int_arg(field, text, lo, hi=None):
    allowed = f"an integer >= {lo}" if hi is None else f"an integer in {lo}..{hi}"
    try:
        v = int(str(text), 10)
    except ValueError:
        raise ModelError(field, text, allowed) from None
    if v < lo or (hi is not None and v > hi):
        raise ModelError(field, text, allowed)
    return v


def strategy_help() -> str:
    from ebvs_hybrid.hybrid.strategies import plugins

    return "; ".join(f"{p.name}: {p.help}" for p in plugins()) + ". Default: the scenario's own"
