"""The flow kernel's vectors (:mod:`ebvs_hybrid.engines.codegen.flow_layout`): the mode
vector's slots and a step's row, sized by the joints and, for the state and its stages, by
the state (the joint-velocity servo's ``[q; w]``)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from ebvs_hybrid.engines.codegen.flow_layout import (
    MODE_SIZE,
    TIME_SLOTS,
    mode_size,
    noise_slot,
    row_layout,
    target_slot,
    wake_offset,
)


@pytest.mark.parametrize("state", [7, 14])
def test_the_row_tiles_without_gaps_and_sizes_the_state(state):
    n, N = 7, 5
    lay = row_layout(n, N, state)
    parts = [v for k, v in lay.items() if k not in ("f", "size")]
    used = np.zeros(lay["size"], int)
    for s in parts:
        used[s] += 1
    assert np.all(used == 1)
    assert lay["y"].stop - lay["y"].start == state and lay["K"].stop - lay["K"].start == 7 * state
    assert lay["f"] == slice(lay["K"].stop - state, lay["K"].stop)  # K_6: the flow at the step end
    assert lay["A"].stop - lay["A"].start == 2 * N * n  # the scan's A: the joints', whatever the state
    assert row_layout(n, N) == row_layout(n, N, n)


def test_the_mode_vector_slots_are_disjoint():
    spec = SimpleNamespace(npts=4, odometry=True, planned=2, wake_px=2.0, target0=(1,), noise=True)
    used = np.zeros(mode_size(spec), int)
    used[:MODE_SIZE] += 1
    used[MODE_SIZE : MODE_SIZE + 3 * 4 + 6 * 3] += 1  # the odometry's points, the waypoints
    used[wake_offset(spec) : wake_offset(spec) + 12] += 1
    for k in range(TIME_SLOTS):
        used[target_slot(spec, k)] += 1
        used[noise_slot(spec, k)] += 1
    assert np.all(used == 1)
