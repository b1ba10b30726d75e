"""Reading the declarative model files (TOML) shipped in ``models/``.

Every value is checked where it is read: a bad one raises :class:`~ebvs_hybrid.errors.ModelError`
naming the dotted field, the value and what is allowed. Degrees in files become radians here.
"""

from __future__ import annotations

import math
import os
import stat
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.model.camera import PinholeCamera
from ebvs_hybrid.model.robot import DHRobot

__all__ = ["Fields", "read_toml", "builtin_names", "builtin_path", "load_robot", "load_camera", "pa10"]


def _models_root():
    return resources.files("ebvs_hybrid.models")


def builtin_names(kind: str) -> list[str]:
    """Names of the built-in models of one kind: ``robots``, ``cameras`` or ``scenarios``."""
    folder = _models_root() / kind
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def builtin_path(kind: str, name: str):
    """The resource of built-in model ``name``; a clear error when there is none."""
    if name not in builtin_names(kind):
        raise ModelError(kind[:-1], name, "one of " + ", ".join(builtin_names(kind)) + " or a .toml file")
    return _models_root() / kind / f"{name}.toml"


MAX_MODEL_BYTES = 16 * 2**20  # a model file is a few kB; /dev/zero must not be read forever


def _read_model_bytes(path, what: str) -> bytes:
    """The bytes of a model file: a regular file (not a directory, a device or a pipe, which
    could block or never end) of at most :data:`MAX_MODEL_BYTES`."""
    if isinstance(path, (str, os.PathLike)):
        p = Path(path)
        if not stat.S_ISREG(p.stat().st_mode):
            raise ModelError(what, str(path), "a regular TOML file (not a directory, device or pipe)")
        with open(p, "rb") as fh:
            data = fh.read(MAX_MODEL_BYTES + 1)
    else:  # a resource inside the installed package
        data = path.read_bytes()
    if len(data) > MAX_MODEL_BYTES:
        raise ModelError(what, str(path), f"a TOML file of at most {MAX_MODEL_BYTES} bytes")
    return data


def read_toml(path, what: str = "file") -> dict:
    """Parse a TOML file; a missing, unreadable or malformed file is a one-line error."""
    try:
        data = _read_model_bytes(path, what)
    except (OSError, ValueError) as exc:
        if isinstance(exc, ModelError):
            raise
        raise ModelError(what, str(path), f"a readable TOML file ({type(exc).__name__})") from None
    try:
        return tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise ModelError(what, str(path), "UTF-8 text in TOML format") from None
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(what, str(path), f"valid TOML ({exc})") from None
    except ValueError as exc:  # tomllib lets int() errors through (an integer > 4300 digits)
        raise ModelError(what, str(path), f"valid TOML ({type(exc).__name__}: {str(exc)[:60]})") from None
    except RecursionError:  # arrays or inline tables nested a thousand deep
        raise ModelError(what, str(path), "valid TOML (nested too deep)") from None


class Fields:
    """Typed, checked access to one TOML table, with dotted names for errors.

    >>> f = Fields({"lambda": 0.1}, "control")
    >>> f.number("lambda", gt=0)
    0.1
    """

    def __init__(self, table, path: str):
        if not isinstance(table, dict):
            raise ModelError(path or "file", type(table).__name__, "a table")
        self.table = table
        self.path = path
        self.used: set[str] = set()

    def name(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def has(self, key: str) -> bool:
        return key in self.table

    def raw(self, key: str, default=...):
        self.used.add(key)
        if key not in self.table:
            if default is ...:
                raise ModelError(self.name(key), "missing", "a value (this field is required)")
            return default
        return self.table[key]

    def sub(self, key: str, required: bool = True) -> Fields:
        val = self.raw(key, ... if required else {})
        if not isinstance(val, dict):
            raise ModelError(self.name(key), val, "a table")
        return Fields(val, self.name(key))

    def number(self, key, default=..., gt=None, ge=None, le=None, lt=None) -> Any:  # float; None if default None
        val = self.raw(key, default)
        if val is None:
            return None
        if isinstance(val, bool) or not isinstance(val, (int, float)):
            raise ModelError(self.name(key), val, "a number")
        given = val
        try:
            val = float(val)
        except OverflowError:  # an integer beyond the float range
            val = math.inf if val > 0 else -math.inf
        bounds = []
        if gt is not None:
            bounds.append(f"> {gt:g}")
        if ge is not None:
            bounds.append(f">= {ge:g}")
        if lt is not None:
            bounds.append(f"< {lt:g}")
        if le is not None:
            bounds.append(f"<= {le:g}")
        ok = math.isfinite(val)
        ok = ok and (gt is None or val > gt) and (ge is None or val >= ge)
        ok = ok and (lt is None or val < lt) and (le is None or val <= le)
        if not ok:
            raise ModelError(self.name(key), given, "a finite number" + (" " + " and ".join(bounds) if bounds else ""))
        return val

    def integer(self, key, default=..., ge=None, le=None) -> int:
        val = self.raw(key, default)
        if isinstance(val, bool) or not isinstance(val, int):
            raise ModelError(self.name(key), val, "an integer")
        if (ge is not None and val < ge) or (le is not None and val > le):
            span = (
                f"{ge}..{le}" if ge is not None and le is not None else (f">= {ge}" if ge is not None else f"<= {le}")
            )
            raise ModelError(self.name(key), val, f"an integer {'in ' if '..' in span else ''}{span}")
        return val

    def string(self, key, default=..., choices=None) -> str:
        val = self.raw(key, default)
        if not isinstance(val, str):
            raise ModelError(self.name(key), val, "a string")
        try:
            val.encode("utf-8")
        except UnicodeEncodeError:  # a lone surrogate: only possible from a Python dict
            raise ModelError(self.name(key), val, "a string of valid Unicode text") from None
        if choices is not None and val not in choices:
            raise ModelError(self.name(key), val, "one of " + ", ".join(choices))
        return val

    def vector(self, key, n: int, default=..., lo=None, hi=None) -> Any:  # ndarray; None if default None
        val = self.raw(key, default)
        if val is None:
            return None
        if (
            not isinstance(val, list)
            or len(val) != n
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in val)
        ):
            raise ModelError(self.name(key), val, f"a list of {n} numbers")
        try:
            arr = np.array(val, dtype=float)
        except OverflowError:  # an integer beyond the float range
            raise ModelError(self.name(key), val, f"a list of {n} finite numbers") from None
        if not np.all(np.isfinite(arr)):
            raise ModelError(self.name(key), val, f"a list of {n} finite numbers")
        if (lo is not None and np.any(arr < lo)) or (hi is not None and np.any(arr > hi)):
            raise ModelError(self.name(key), val, f"numbers in {lo:g}..{hi:g}")
        return arr

    def done(self):
        """Reject keys nobody read: a typo must not silently become a default."""
        extra = sorted(set(self.table) - self.used)
        if extra:
            allowed = ", ".join(sorted(self.used)) or "none"
            key = extra[0]
            if isinstance(key, str) and "." in key:  # "control.lambda" = 1 is one key with a dot in it
                section, _, rest = key.partition(".")
                raise ModelError(
                    self.name(repr(key)),
                    "a quoted key with a dot",
                    f"a key of this table ({allowed}); for the field write {section}.{rest} unquoted, "
                    f"or {rest} under [{section}]",
                )
            raise ModelError(self.name(key), "unknown key", f"one of {allowed}")


def exact_degrees(rad) -> list[float]:
    """Degrees that read back to exactly ``rad``: for each angle the float nearest to
    ``degrees(x)`` (a few ulps away at most) whose ``np.radians`` is ``x`` bit for bit, so
    that an export round-trips (a joint 1 ulp inside its limit stays inside).

    >>> x = np.radians(254.99999999999997)
    >>> bool(np.radians(exact_degrees([x])[0]) == x)
    True
    """
    return [_exact_degree(x) for x in np.asarray(rad, dtype=float).ravel().tolist()]


def _exact_degree(x: float) -> float:
    d = math.degrees(x)
    lo = hi = d
    for _ in range(64):  # outwards from degrees(x), one ulp at a time
        for c in (lo, hi):
            if float(np.radians(c)) == x:
                return c
        lo, hi = math.nextafter(lo, -math.inf), math.nextafter(hi, math.inf)
    return d


def robot_from_table(f: Fields) -> DHRobot:
    n = len(f.table.get("d_m", [])) if isinstance(f.table.get("d_m"), list) else 0
    if not 1 <= n <= 20:
        raise ModelError(f.name("d_m"), f.table.get("d_m", "missing"), "a list of 1 to 20 link offsets")
    a = f.vector("a_m", n, lo=-10, hi=10)
    d = f.vector("d_m", n, lo=-10, hi=10)
    alpha = np.radians(f.vector("alpha_deg", n, lo=-360, hi=360))
    offset = np.radians(f.vector("offset_deg", n, default=[0.0] * n, lo=-360, hi=360))
    lo = np.radians(f.vector("qlim_lower_deg", n, lo=-720, hi=720))
    hi = np.radians(f.vector("qlim_upper_deg", n, lo=-720, hi=720))
    if np.any(lo >= hi):
        raise ModelError(f.name("qlim_lower_deg"), np.degrees(lo).tolist(), "each lower limit below its upper limit")
    # The actuators' limits (optional: a robot without them cannot run a scenario with limits).
    qd_max = f.vector("qd_max_deg_s", n, default=None, lo=1e-3, hi=1e4)
    qdd_max = f.vector("qdd_max_deg_s2", n, default=None, lo=1e-3, hi=1e6)
    robot = DHRobot(
        name=f.string("name"),
        dh=np.column_stack([a, d, alpha, offset]),
        qlim=np.vstack([lo, hi]),
        source=f.string("source", ""),
        description=f.string("description", ""),
        qd_max=None if qd_max is None else np.radians(qd_max),
        qdd_max=None if qdd_max is None else np.radians(qdd_max),
    )
    f.done()
    return robot


def robot_to_table(robot: DHRobot) -> dict:
    a, d, alpha, offset = robot.dh.T
    return {
        "name": robot.name,
        "description": robot.description,
        "source": robot.source,
        "a_m": a.tolist(),
        "d_m": d.tolist(),
        "alpha_deg": exact_degrees(alpha),
        "offset_deg": exact_degrees(offset),
        "qlim_lower_deg": exact_degrees(robot.qlim[0]),
        "qlim_upper_deg": exact_degrees(robot.qlim[1]),
        **{
            key: exact_degrees(x)
            for key, x in (("qd_max_deg_s", robot.qd_max), ("qdd_max_deg_s2", robot.qdd_max))
            if x is not None
        },
    }


def camera_from_table(f: Fields) -> PinholeCamera:
    cam = PinholeCamera(
        fx=f.number("fx_px", ge=1, le=1e6),
        fy=f.number("fy_px", ge=1, le=1e6),
        cx=f.number("cx_px", ge=0, le=1e5),
        cy=f.number("cy_px", ge=0, le=1e5),
        width=f.integer("width_px", ge=16, le=100_000),
        height=f.integer("height_px", ge=16, le=100_000),
        name=f.string("name", "camera"),
    )
    f.string("description", "")
    f.done()
    return cam


def camera_to_table(cam: PinholeCamera) -> dict:
    return {
        "name": cam.name,
        "fx_px": cam.fx,
        "fy_px": cam.fy,
        "cx_px": cam.cx,
        "cy_px": cam.cy,
        "width_px": cam.width,
        "height_px": cam.height,
    }


def load_robot(name_or_table="pa10", path: str = "robot") -> DHRobot:
    """A robot from a built-in name (``models/robots/``) or an inline table."""
    if isinstance(name_or_table, str):
        return robot_from_table(Fields(read_toml(builtin_path("robots", name_or_table)), ""))
    return robot_from_table(Fields(name_or_table, path))


def load_camera(name_or_table="webcam-640x480", path: str = "camera") -> PinholeCamera:
    """A camera from a built-in name (``models/cameras/``) or an inline table."""
    if isinstance(name_or_table, str):
        return camera_from_table(Fields(read_toml(builtin_path("cameras", name_or_table)), ""))
    return camera_from_table(Fields(name_or_table, path))


def pa10(model: str = "pa10") -> DHRobot:
    """The Mitsubishi PA-10 (PA10-7C) built from ``models/robots/<model>.toml``."""
    return load_robot(model)
