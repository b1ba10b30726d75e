"""Work bounded up front: a run (or a batch of runs) that cannot finish is refused before it starts.

A run of the sampled engine is at most ``K = ⌊t_max / T⌋ + 1`` frames; the continuous engine
also takes at least ``t_max / max_step`` solver steps (its step bound, ``hybrid.max_step_s``,
default ``T/2``). Both are refused beyond :data:`MAX_FRAMES` / :data:`MAX_STEPS`, with one
line naming the fields and the bound. A batch of ``N`` runs holds ``N`` states at once and is
refused when it would not fit in half the available memory.

>>> from ebvs_hybrid.scenario.definition import load_scenario
>>> check_work(load_scenario("paper-5.1"), "continuous")  # 751 frames, 1500 steps: fine
>>> frames(load_scenario("paper-5.1"))
751
"""

from __future__ import annotations

import math

from ebvs_hybrid.errors import ModelError

__all__ = ["MAX_FRAMES", "MAX_STEPS", "available_bytes", "batch_capacity", "check_batch", "check_work", "frames"]

MAX_FRAMES = 1_000_000  # e.g. t_max = 3600 s at T = 3.6 ms
MAX_STEPS = 1_000_000  # the continuous engine does ~6k steps/s on the paper scenarios: minutes, not hours
BATCH_BYTES_PER_RUN = 4096  # a batch run's state, outputs and records (measured ~2.5 kB, rounded up)


def frames(sc) -> int:
    """The most frames a run of ``sc`` takes: ``⌊t_max / T⌋ + 1``."""
    return int(math.floor(sc.t_max / sc.frame_period)) + 1


def available_bytes() -> int | None:
    """``MemAvailable`` of ``/proc/meminfo``, or None where there is none."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def check_work(sc, engine: str, batch: bool = False) -> None:
    """Refuse a run of ``sc`` on ``engine`` whose frames or solver steps exceed the bounds,
    and an event camera on a sampled batch (the sampled engine emulates it on single runs; the
    continuous engine's ideal sensor is its wake guard, on single runs and in sweeps, whose
    continuous rows are single runs)."""
    if sc.sensor.is_event_camera and batch and str(getattr(engine, "value", engine)) != "continuous":
        raise ModelError(
            "sensor.kind",
            sc.sensor.kind.value,
            "frame, or event-camera on single sampled runs and on the continuous engine (not a sampled batch)",
        )
    k = frames(sc)
    if k > MAX_FRAMES:
        raise ModelError(
            "termination.t_max_s / control.frame_period_s",
            f"{sc.t_max!r} s / {sc.frame_period!r} s = {k} frames",
            f"at most {MAX_FRAMES} frames a run (a shorter t_max or a longer frame period)",
        )
    if str(getattr(engine, "value", engine)) == "continuous":
        steps = sc.t_max / sc.step_bound
        if steps > MAX_STEPS:
            raise ModelError(
                "hybrid.max_step_s",
                sc.step_bound,
                f"at least t_max / {MAX_STEPS} = {sc.t_max / MAX_STEPS!r} s (t_max {sc.t_max!r} s; "
                f"{steps:.3g} steps would not finish)",
            )


def batch_capacity() -> int | None:
    """The most runs a batch holds at once: half the available memory at
    :data:`BATCH_BYTES_PER_RUN` a run (None where the memory is unknown)."""
    avail = available_bytes()
    return None if avail is None else max(1, avail // 2 // BATCH_BYTES_PER_RUN)


def check_batch(n_runs: int, field: str = "n") -> None:
    """Refuse a batch of ``n_runs`` runs held at once that would not fit in half the memory."""
    most = batch_capacity()
    if most is None:
        return
    avail = available_bytes() or 0
    if n_runs > most:
        raise ModelError(
            field, n_runs, f"at most {most} runs at once ({avail / 2**30:.1f} GiB available; split the batch)"
        )
