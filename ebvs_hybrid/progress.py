"""Progress on stderr where a person watches: one definition for every command.

On a terminal a tqdm bar (redrawn in place, gone when done); anywhere else (a log file, a
notebook, CI) a plain line every :func:`interval` seconds ::

    sweep paper-5.1: 1200/3000 runs (40.0%), 96.3 runs/s, 12 s

and a last one when the work ends, if a line was written at all (so a command that ends
within the interval writes nothing) and the count moved since. Work of no known size (``ebvs compare``'s stages) says
each stage as it starts, with the seconds since the first (:func:`notes`). ``show=False`` (the commands' ``--quiet``) writes
nothing. The interval is :data:`DEFAULT_INTERVAL_S` seconds, or the environment's
``EBVS_PROGRESS_INTERVAL`` (seconds, > 0).

Example
-------
>>> import io
>>> out = io.StringIO()
>>> with bar(total=3, desc="demo", show=True, stream=out, interval_s=0.0) as b:
...     b.update(2)
>>> out.getvalue().splitlines()[0].startswith("demo: 2/3 runs (66.7%)")
True
"""

from __future__ import annotations

import math
import os
import sys
import time

__all__ = ["bar", "notes", "interval", "is_terminal", "DEFAULT_INTERVAL_S", "ENV"]

DEFAULT_INTERVAL_S = 5.0
ENV = "EBVS_PROGRESS_INTERVAL"


def interval() -> float:
    """Seconds between lines on a non-terminal: ``$EBVS_PROGRESS_INTERVAL`` if it is a
    number > 0, else :data:`DEFAULT_INTERVAL_S`."""
    try:
        s = float(os.environ.get(ENV, ""))
    except ValueError:
        return DEFAULT_INTERVAL_S
    return s if math.isfinite(s) and s > 0 else DEFAULT_INTERVAL_S


def is_terminal(stream=None) -> bool:
    """Whether ``stream`` (default stderr) is a terminal."""
    stream = sys.stderr if stream is None else stream
    return bool(getattr(stream, "isatty", lambda: False)())


class Lines:
    """The non-terminal progress: tqdm's ``update``, ``set_description``, ``close`` and
    iteration, written as a line every ``interval_s`` seconds."""

    def __init__(self, iterable=None, total=None, desc="", unit="run", initial=0, stream=None, interval_s=None):
        self.iterable, self.desc, self.unit = iterable, desc, unit
        self.total = len(iterable) if total is None and hasattr(iterable, "__len__") else total
        self.n = self.start_n = initial
        self.stream = sys.stderr if stream is None else stream
        self.every = interval() if interval_s is None else float(interval_s)
        self.t0 = self.last = time.monotonic()
        self.said = None  # the count of the last line written (None: none yet)

    def __enter__(self):
        return self

    def __exit__(self, kind, value, tb):
        self.close(finished=kind is None)

    def __iter__(self):
        for item in self.iterable:
            yield item
            self.update()

    def set_description(self, desc: str, refresh: bool = True) -> None:
        self.desc = desc

    def update(self, n: int = 1) -> None:
        self.n += n
        now = time.monotonic()
        if now - self.last >= self.every:
            self.last = now
            self._line(now)

    def close(self, finished: bool = True) -> None:
        """The last line, if a line was written and the count moved since (not when
        interrupted: the command says that in its own line)."""
        if finished and self.said is not None and self.said != self.n:
            self._line(time.monotonic())

    def _line(self, now: float) -> None:
        dt = now - self.t0
        done = f"{self.n}/{self.total}" if self.total else f"{self.n}"
        share = f" ({100 * self.n / self.total:.1f}%)" if self.total else ""
        rate = (self.n - self.start_n) / dt if dt > 0 else 0.0
        text = f"{self.desc}: {done} {self.unit}s{share}, {rate:.3g} {self.unit}s/s, {dt:.0f} s"
        print(text, file=self.stream, flush=True)
        self.said = self.n


def bar(
    iterable=None,
    total=None,
    desc="",
    unit="run",
    show=True,
    initial=0,
    stream=None,
    interval_s=None,
    announce=False,
    **tqdm_kw,
):
    """Progress over ``total`` units (or the items of ``iterable``) on ``stream`` (default
    stderr): a tqdm bar on a terminal (``tqdm_kw`` passed on), :class:`Lines` elsewhere,
    nothing for ``show=False`` (a disabled tqdm: the same methods). ``announce``: on a
    non-terminal, a line ``desc`` at once (work of one long step, which no interval would
    show before it ends). Use it as a context manager."""
    stream = sys.stderr if stream is None else stream
    if show and not is_terminal(stream):
        if announce:
            print(desc, file=stream, flush=True)
        return Lines(iterable, total, desc, unit, initial, stream, interval_s)
    from tqdm import tqdm

    kw = dict(total=total, desc=desc, unit=unit, initial=initial, disable=not show, file=stream, leave=False)
    return tqdm(iterable, **(kw | tqdm_kw))


def notes(show=True, stream=None):
    """A ``say(label)`` that writes ``label [12 s]`` (seconds since the first label) on
    ``stream`` (default stderr), or None for ``show=False``: the stages of work of no known
    size.

    >>> import io
    >>> out = io.StringIO()
    >>> say = notes(stream=out)
    >>> say("ibvs")
    >>> out.getvalue()
    'ibvs [0 s]\\n'
    """
    if not show:
        return None
    t0: list[float] = []

    def say(label: str) -> None:
        now = time.monotonic()
        t0[:] = t0 or [now]
        print(f"{label} [{now - t0[0]:.0f} s]", file=sys.stderr if stream is None else stream, flush=True)

    return say
