"""Tests of ebvs_hybrid.hybrid.regions: ON band / ON squares / OFF partition, guards, the event
detector and the crossing log."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.hybrid.regions import REGION_NAMES, Crossing, Regions, any_on, detect_on

SETTINGS = settings(max_examples=50, deadline=None)

W, H_IMG, BAND, SQUARE = 640, 480, 60.0, 60.0
S_STAR = np.array([[249.0, 382.0, 388.0, 247.0], [156.0, 156.0, 305.0, 304.0]])
REG = Regions(W, H_IMG, BAND, SQUARE, S_STAR)
N = S_STAR.shape[1]

pixel_u = st.floats(0.0, float(W))
pixel_v = st.floats(0.0, float(H_IMG))


@st.composite
def feature_sets(draw, lo=0.0):
    """(2, N) image points, anywhere in (or slightly beyond, lo < 0) the image."""
    u = [draw(st.floats(lo, W - lo)) for _ in range(N)]
    v = [draw(st.floats(lo, H_IMG - lo)) for _ in range(N)]
    return np.array([u, v])


@st.composite
def near_star(draw):
    """(2, N) points within ~2 squares of their desired positions: exercises the squares."""
    d = np.array([[draw(st.floats(-SQUARE, SQUARE)) for _ in range(N)] for _ in range(2)])
    return S_STAR + d


memberships = arrays(np.bool_, (N, 2))


def in_band_ref(u, v):
    return min(u, W - u, v, H_IMG - v) < BAND


def in_square_ref(u, v, i):
    return max(abs(u - S_STAR[0, i]), abs(v - S_STAR[1, i])) < SQUARE / 2


# ---------------------------------------------------------------- partition and guards


def test_region_names():
    assert REGION_NAMES == ("band", "square")
    assert REG.n == N


def test_partition_every_integer_pixel():
    """For every pixel (u, v) and each feature i, exactly one of band / own square / OFF."""
    u, v = np.meshgrid(np.arange(W, dtype=float), np.arange(H_IMG, dtype=float), indexing="ij")
    u, v = u.ravel(), v.ravel()
    uv = np.stack([np.repeat(u[:, None], N, 1), np.repeat(v[:, None], N, 1)])  # (2, M, N)
    band = REG.band_guard(uv) > 0
    square = REG.square_guard(uv) > 0
    off = ~band & ~square
    assert np.all(band.astype(int) + square.astype(int) + off.astype(int) == 1)
    # independent definitions of the regions
    band_ref = np.minimum.reduce([u, W - u, v, H_IMG - v]) < BAND
    assert np.array_equal(band, np.repeat(band_ref[:, None], N, 1))
    for i in range(N):
        sq_ref = np.maximum(np.abs(u - S_STAR[0, i]), np.abs(v - S_STAR[1, i])) < SQUARE / 2
        assert np.array_equal(square[:, i], sq_ref)
        assert sq_ref.sum() == 59 * 59  # open square of side 60 holds 59 x 59 integer pixels
    assert np.all(off.sum(axis=0) > 0)


@SETTINGS
@given(st.one_of(feature_sets(), near_star()))
def test_partition_and_membership_match_definition(uv):
    m = REG.membership(uv)
    assert m.shape == (N, 2) and m.dtype == bool
    for i in range(N):
        band, square = bool(m[i, 0]), bool(m[i, 1])
        off = not band and not square
        assert band + square + off == 1
        assert band == in_band_ref(uv[0, i], uv[1, i])
        assert square == in_square_ref(uv[0, i], uv[1, i], i)


@SETTINGS
@given(st.one_of(feature_sets(lo=-100.0), near_star()))
def test_guard_sign_agrees_with_membership(uv):
    g = REG.guards(uv)
    assert g.shape == (N, 2)
    assert np.array_equal(REG.membership(uv), g > 0)
    for i in range(N):
        u, v = uv[:, i]
        # guards are signed distances in pixels
        assert g[i, 0] == pytest.approx(BAND - min(u, W - u, v, H_IMG - v))
        assert g[i, 1] == pytest.approx(SQUARE / 2 - max(abs(u - S_STAR[0, i]), abs(v - S_STAR[1, i])))
        assert (g[i, 0] > 0) == in_band_ref(u, v)


def test_outside_the_image_is_band_and_boundaries_are_outside():
    uv = np.array([[-5.0, 700.0, 320.0, 60.0], [240.0, 240.0, 500.0, 240.0]])
    m = REG.membership(uv)
    assert m[:3, 0].all()  # beyond the border counts as band
    assert not m[3, 0]  # exactly on the inner band edge: outside
    edge = S_STAR.copy()
    edge[0] += SQUARE / 2  # exactly on each square's right edge
    assert not REG.membership(edge)[:, 1].any()
    assert REG.membership(S_STAR)[:, 1].all()
    assert not REG.membership(S_STAR)[:, 0].any()


# ---------------------------------------------------------------- detector and events


@SETTINGS
@given(memberships, st.booleans())
def test_detect_on(member, first):
    assert detect_on(member, first) == (first or bool(member.any()))
    assert any_on(member) == bool(member.any())


@SETTINGS
@given(st.one_of(feature_sets(), near_star()), st.one_of(feature_sets(), near_star()))
def test_a_membership_change_is_a_guard_sign_change(uv0, uv1):
    before, after = REG.membership(uv0), REG.membership(uv1)
    g0, g1 = REG.guards(uv0), REG.guards(uv1)
    for i, k in np.argwhere(before != after):
        if after[i, k]:  # in
            assert g0[i, k] <= 0 < g1[i, k]
        else:  # out
            assert g1[i, k] <= 0 < g0[i, k]


def test_crossing_as_dict():
    c = Crossing(t=0.5, j=3, feature=2, region="band", direction="in", event=True)
    assert c.as_dict() == {"t": 0.5, "j": 3, "feature": 2, "region": "band", "direction": "in", "event": True}


# ---------------------------------------------------------------- validation


@pytest.mark.parametrize(
    "s_star",
    [
        [[70.0, 382.0], [240.0, 156.0]],  # square reaches into the left band
        [[320.0], [430.0]],  # into the bottom band
        [[600.0], [240.0]],  # into the right band
        [[320.0], [80.0]],  # into the top band
        [[20.0], [20.0]],  # inside the band itself
    ],
)
def test_squares_overlapping_the_band_raise(s_star):
    with pytest.raises(ModelError) as info:
        Regions(W, H_IMG, BAND, SQUARE, np.array(s_star))
    assert info.value.field == "regions.square_px"
    assert "\n" not in str(info.value)


def test_square_touching_the_band_is_allowed():
    Regions(W, H_IMG, BAND, SQUARE, np.array([[90.0, 550.0], [90.0, 390.0]]))


@pytest.mark.parametrize(
    "band, square", [(0.0, 60.0), (-1.0, 60.0), (240.0, 10.0), (float("nan"), 60.0), (60.0, 0.0), (60.0, -5.0)]
)
def test_bad_sizes_raise(band, square):
    with pytest.raises(ModelError):
        Regions(W, H_IMG, band, square, np.array([[320.0], [240.0]]))
