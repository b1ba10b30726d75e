"""The ``ebvs`` command.

::

    ebvs scenarios [--json]
    ebvs scenario export NAME
    ebvs simulate NAME|FILE [--strategy S] [--engine {continuous,sampled}] [--backend B] [--json] [--out DIR] [--certificates]
    ebvs check NAME|FILE [--spec NAME|FORMULA] [--json]      (ebvs_hybrid.cli.specs)
    ebvs falsify NAME|FILE --spec NAME --budget N --seed K --out worst.toml [--json]
    ebvs linear | reproduce | sweep | report | demo

S is any registered strategy (``ebvs simulate --help`` lists them: the built-in ibvs, hold,
predict, odometry, predict-fov, and any plug-in of :mod:`ebvs_hybrid.hybrid.strategies`). B is what
computes the numbers (``simulate`` and ``sweep``): ``auto`` (default), ``compiled``,
``reference``, or the sampled engine's ``vm``.

Bad input gets one line on stderr naming the field, the value and what is allowed, and
exit status 2; nothing is written.
"""

from __future__ import annotations

import signal
import sys
import threading

from ebvs_hybrid.cli.parser import build_parser
from ebvs_hybrid.errors import EbvsError, ModelError

__all__ = ["main"]


def _error(message) -> int:
    """Bad input: one line on stderr (line breaks and lone surrogates escaped), status 2."""
    from ebvs_hybrid.errors import printable

    print(f"ebvs: error: {printable(' '.join(str(message).splitlines()))}", file=sys.stderr)
    return 2


def _check_argv(argv):
    """Arguments given in-process must be strings without NUL (a real command line cannot
    hold one; a path with one would make the file system calls raise)."""
    for arg in argv:
        if not isinstance(arg, str) or "\x00" in arg:
            raise ModelError("argument", arg, "a string without NUL characters")


class Terminated(BaseException):
    """SIGTERM, raised where the process is so that files are closed, locks released and
    staging directories removed on the way out (as for Ctrl-C)."""


def _terminate(signum, frame):
    raise Terminated


def main(argv=None) -> int:
    in_main = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGTERM, _terminate) if in_main else None
    try:
        return _main(argv)
    finally:
        if in_main:
            signal.signal(signal.SIGTERM, old)


def _main(argv) -> int:
    try:
        if argv is not None:
            _check_argv(argv)
        a = build_parser().parse_args(argv)
        return a.func(a)
    except EbvsError as exc:
        return _error(exc)
    except KeyboardInterrupt:
        print("ebvs: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print("ebvs: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
    except BrokenPipeError:
        return 0
    except OSError as exc:  # an output path that cannot be written (permission, not a directory...)
        where = exc.filename if exc.filename is not None else "output"
        return _error(f"{where}: got {exc.strerror or type(exc).__name__}; allowed: a path that can be written")
    except SystemExit as exc:  # argparse's --help (errors are raised as EbvsError above)
        return 0 if exc.code in (None, 0) else 2


if __name__ == "__main__":
    sys.exit(main())
