"""The spans of a hybrid arc spent in ON or in OFF: maximal runs of samples of one kind.

>>> import numpy as np
>>> t = np.arange(5.0); mode = np.array(["ON", "OFF_HOLD", "OFF_HOLD", "ON", "ON"])
>>> off_spans(t, mode), on_spans(t, mode)
([(1.0, 3.0, 'OFF_HOLD')], [(0.0, 1.0, 'ON'), (3.0, 4.0, 'ON')])
"""

from __future__ import annotations

import numpy as np

from ebvs_hybrid.hybrid.modes import Mode

__all__ = ["off_spans", "on_spans"]


def _spans(t, mode, wanted) -> list[tuple[float, float, str]]:
    spans, start = [], None
    for k in range(len(t)):
        inside = wanted(mode[k])
        if inside and start is None:
            start = k
        if start is not None and (not inside or k == len(t) - 1):
            spans.append((float(t[start]), float(t[k]), str(mode[start])))
            start = None
    return spans


def off_spans(t: np.ndarray, mode: np.ndarray) -> list[tuple[float, float, str]]:
    """Maximal intervals ``(t_start, t_end, mode)`` spent in an OFF mode."""
    return _spans(t, mode, lambda m: m != Mode.ON.value)


def on_spans(t: np.ndarray, mode: np.ndarray) -> list[tuple[float, float, str]]:
    """Maximal intervals ``(t_start, t_end, "ON")`` spent in ON (a zero-length visit counts)."""
    return _spans(t, mode, lambda m: m == Mode.ON.value)
