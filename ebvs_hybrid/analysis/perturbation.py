"""Monte Carlo perturbations of a scenario's initial joints.

Run ``i`` of an ``n``-run study starts at ``q0 + Δq_i`` with ``Δq_i ~ N(0, (scale ·
joint_sigma_deg)² I)`` per joint (degrees; ``joint_sigma_deg`` from the scenario's
``[perturbation]`` table), drawn from child ``i`` of ``np.random.SeedSequence(seed)``: a row
depends only on ``(seed, i)``, not on ``n`` nor on who executes it. Used by the sweeps
(:mod:`ebvs_hybrid.analysis.sweep`) and the batch engine (:mod:`ebvs_hybrid.engines.sampled.batch`).
"""

from __future__ import annotations

import numpy as np

from ebvs_hybrid.errors import ModelError

__all__ = ["draw_perturbations"]


def _check_n(n):
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ModelError("n", n, "an integer >= 1")
    return int(n)


def _check_seed(seed):
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ModelError("seed", seed, "an integer >= 0")
    return int(seed)


def _check_scale(scale):
    try:
        x = float(scale)
    except (TypeError, ValueError):
        raise ModelError("scale", scale, "a finite number >= 0") from None
    if not (np.isfinite(x) and x >= 0):
        raise ModelError("scale", scale, "a finite number >= 0")
    return x


def draw_perturbations(scenario, n: int, seed: int, scale: float = 1.0) -> np.ndarray:
    """The ``(n, 7)`` joint perturbations in **degrees** of an ``n``-run sweep (see the
    module docstring for the distribution). Row ``i`` depends only on ``(seed, i)`` and the
    scenario's ``joint_sigma_deg``; ``scale`` multiplies that standard deviation.
    Add ``np.radians(row)`` to ``scenario.q0`` to get the start."""
    from ebvs_hybrid.scenario.definition import load_scenario

    sc = load_scenario(scenario)
    n = _check_n(n)
    seed = _check_seed(seed)
    scale = _check_scale(scale)
    sigma = scale * float(sc.joint_sigma_deg)
    dim = sc.q0.shape[0]
    return _spawned_normals(seed, n, dim) * sigma


def _spawned_normals(seed: int, n: int, dim: int) -> np.ndarray:
    """``np.random.default_rng(child).normal(0.0, 1.0, dim)`` for each child of
    ``np.random.SeedSequence(seed).spawn(n)``, as an ``(n, dim)`` array. The children's PCG64
    states come from SeedSequence's hash, computed for all children at once on uint32 arrays
    (numpy's algorithm, whose streams numpy keeps stable); each row is then drawn by one
    generator set to that state. The first and last rows are checked against numpy's own
    objects; on any difference every row is drawn the slow way."""
    out = np.empty((n, dim))
    if n == 0:
        return out

    def slow():
        for i, child in enumerate(np.random.SeedSequence(seed).spawn(n)):
            out[i] = np.random.default_rng(child).normal(0.0, 1.0, dim)
        return out

    try:
        words = _child_state_words(seed, n)
    except Exception:
        return slow()
    bg = np.random.PCG64(0)
    gen = np.random.Generator(bg)
    mult = (2549297995355413924 << 64) + 4865540595714422341
    mask = (1 << 128) - 1
    hi_s, lo_s, hi_i, lo_i = (words[:, c].tolist() for c in range(4))
    state = {"bit_generator": "PCG64", "state": {"state": 0, "inc": 0}, "has_uint32": 0, "uinteger": 0}
    for i in range(n):  # pcg64_set_seed: state 0, inc = 2·initseq + 1, step, += initstate, step
        inc = ((((hi_i[i] << 64) | lo_i[i]) << 1) | 1) & mask
        st = (inc * 1) & mask  # 0 · mult + inc
        st = (st + ((hi_s[i] << 64) | lo_s[i])) & mask
        st = (st * mult + inc) & mask
        state["state"]["state"], state["state"]["inc"] = st, inc
        bg.state = state
        out[i] = gen.normal(0.0, 1.0, dim)
    for i in {0, n - 1}:
        child = np.random.SeedSequence(seed, spawn_key=(i,))
        if not np.array_equal(np.random.default_rng(child).normal(0.0, 1.0, dim), out[i]):
            return slow()
    return out


def _child_state_words(seed: int, n: int) -> np.ndarray:
    """``SeedSequence(seed).spawn(n)[i].generate_state(4, np.uint64)`` for all i, ``(n, 4)``
    (numpy's SeedSequence: pool of 4 words, hashmix / mix, then the output hash)."""
    M32 = 0xFFFFFFFF
    INIT_A, MULT_A, INIT_B, MULT_B = 0x43B0D7E5, 0x931E8875, 0x8B51F9DD, 0x58F38DED
    MIX_L, MIX_R = 0xCA01F9DD, 0x4973F715
    seed = int(seed)
    if seed < 0:
        raise ValueError("negative seed")
    run = []
    while True:
        run.append(seed & M32)
        seed >>= 32
        if not seed:
            break
    run += [0] * max(0, 4 - len(run))
    idx = np.arange(n, dtype=np.uint64)
    if n - 1 > M32:
        raise ValueError("more than 2**32 children")
    u32 = np.uint32
    entropy = [np.full(n, w, dtype=u32) for w in run] + [idx.astype(u32)]
    hc = [INIT_A]

    def hashmix(value):
        value = value ^ u32(hc[0])
        hc[0] = (hc[0] * MULT_A) & M32
        value = value * u32(hc[0])
        return value ^ (value >> u32(16))

    def mix(x, y):
        r = u32(MIX_L) * x - u32(MIX_R) * y
        return r ^ (r >> u32(16))

    with np.errstate(over="ignore"):
        pool = [hashmix(entropy[i]) for i in range(4)]
        for i_src in range(4):
            for i_dst in range(4):
                if i_src != i_dst:
                    pool[i_dst] = mix(pool[i_dst], hashmix(pool[i_src]))
        for i_src in range(4, len(entropy)):
            for i_dst in range(4):
                pool[i_dst] = mix(pool[i_dst], hashmix(entropy[i_src]))
        h = INIT_B
        state = []
        for i_dst in range(8):
            d = pool[i_dst % 4] ^ u32(h)
            h = (h * MULT_B) & M32
            d = d * u32(h)
            state.append(d ^ (d >> u32(16)))
    lo = np.stack(state[0::2], axis=1).astype(np.uint64)
    hi = np.stack(state[1::2], axis=1).astype(np.uint64)
    return lo | (hi << np.uint64(32))  # little-endian pairs of words
