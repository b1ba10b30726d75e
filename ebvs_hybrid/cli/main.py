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

import sys

from ebvs_hybrid.cli.parser import build_parser
from ebvs_hybrid.errors import EbvsError, ModelError

__all__ = ["main"]


def _error(message) -> int:
    """Bad input: one line on stderr (line breaks and lone surrogates escaped), status 2."""
    from ebvs_hybrid.errors import one_line

    print(f"ebvs: error: {one_line(message)}", file=sys.stderr)
    return 2


def _check_argv(argv):
    """Arguments given in-process must be strings without NUL (a real command line cannot
    hold one; a path with one would make the file system calls raise)."""
    for arg in argv:
        if not isinstance(arg, str) or "\x00" in arg:
            raise ModelError("argument", arg, "a string without NUL characters")


def main(argv=None) -> int:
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
    except BrokenPipeError:
        return 0
    except OSError as exc:  # an output path that cannot be written (permission, not a directory...)
        where = exc.filename if exc.filename is not None else "output"
        return _error(f"{where}: got {exc.strerror or type(exc).__name__}; allowed: a path that can be written")
    except SystemExit as exc:  # argparse's --help (errors are raised as EbvsError above)
        return 0 if exc.code in (None, 0) else 2


if __name__ == "__main__":
    sys.exit(main())
