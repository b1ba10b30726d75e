"""ON / OFF spans of an arc (hybrid/spans.py) against a brute-force reading of the samples."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from ebvs_hybrid.hybrid.modes import Mode
from ebvs_hybrid.hybrid.spans import off_spans, on_spans

MODES = [m.value for m in Mode]


def brute(t, mode, inside):
    """Every maximal run of consecutive samples ``a..b`` of the wanted kind, read one sample
    at a time: it lasts from ``t[a]`` to the first sample after it (or the last sample)."""
    flags = [inside(m) for m in mode]
    out = []
    for a in range(len(t)):
        if flags[a] and (a == 0 or not flags[a - 1]):
            b = a
            while b + 1 < len(t) and flags[b + 1]:
                b += 1
            end = min(b + 1, len(t) - 1)
            out.append((float(t[a]), float(t[end]), str(mode[a])))
    return out


@given(
    st.lists(st.sampled_from(MODES), min_size=0, max_size=40),
    st.lists(st.floats(0.001, 1.0), min_size=40, max_size=40),
)
def test_spans_are_the_maximal_runs_of_the_samples(modes, dts):
    mode = np.array(modes, dtype=object)
    t = np.cumsum(dts[: len(modes)])
    off, on = off_spans(t, mode), on_spans(t, mode)
    assert off == brute(t, mode, lambda m: m != Mode.ON.value)
    assert on == brute(t, mode, lambda m: m == Mode.ON.value)
    for spans, want in ((off, lambda m: m != "ON"), (on, lambda m: m == "ON")):
        starts = [s for s, _, _ in spans]
        assert starts == sorted(starts) and all(s <= e for s, e, _ in spans)
        # every sample but the last lies in a span (from its start to before its end) iff it is
        # of the kind; a last sample of the kind ends the last span
        for k in range(len(t) - 1):
            assert any(s <= t[k] < e for s, e, _ in spans) == want(mode[k])
        if len(t) and want(mode[-1]):
            assert spans[-1][1] == t[-1]
        for (_, e0, _), (s1, _, _) in zip(spans, spans[1:]):
            assert e0 < s1  # maximal: two spans never touch (they would be one)


def test_a_zero_length_visit_and_a_mixed_off_span():
    t = np.arange(6.0)
    mode = np.array(["OFF_HOLD", "OFF_PREDICT", "ON", "OFF_HOLD", "OFF_HOLD", "ON"])
    assert off_spans(t, mode) == [(0.0, 2.0, "OFF_HOLD"), (3.0, 5.0, "OFF_HOLD")]
    assert on_spans(t, mode) == [(2.0, 3.0, "ON"), (5.0, 5.0, "ON")]
    assert off_spans(t[:0], mode[:0]) == on_spans(t[:0], mode[:0]) == []
