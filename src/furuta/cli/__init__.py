"""The ``furuta`` command line: one module per subcommand, listed in :data:`COMMANDS`.

Every error is one line on stderr and exit code 2 (:class:`~furuta.cli.common.CLIError`).  A
subcommand module has ``register(subparsers)``, which adds its parser and sets ``func`` and,
for the commands that check their inputs first, ``validate``: ``validate(args)`` checks every
input and returns the command's plan without computing or writing anything, then
``func(args, plan)`` does the work (:func:`check` runs the first step alone).  The checks and
the choices they make are documented in docs/cli.md.
"""

from __future__ import annotations

import functools
import importlib
import os
import sys
import warnings

from furuta import __version__
from furuta._jit import notify_compilations
from furuta.cli.checks import check_repeats, track_options
from furuta.cli.common import EXIT_USAGE, CLIError, _Parser

#: exit code of an unexpected exception (a bug: FURUTA_DEBUG=1 shows its traceback)
EXIT_INTERNAL = 70

#: the subcommands, in the order ``furuta --help`` lists them (module furuta.cli.NAME each)
COMMANDS = ("simulate", "presets", "lqr", "bench", "reproduce", "sweep", "robustness", "run",
            "hw", "identify", "optimal", "tune", "lab")


def build_parser() -> _Parser:
    parser = _Parser(prog="furuta", description="Furuta pendulum (QUBE-Servo) simulation, "
                     "TECS and energy swing-up, LQR balance.")
    parser.add_argument("--version", action="version", version=f"furuta {__version__}")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    for name in COMMANDS:
        importlib.import_module(f"furuta.cli.{name}").register(sub)
    track_options(parser)
    return parser


_QUIET = (DeprecationWarning, PendingDeprecationWarning, ImportWarning)


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    text = " ".join(str(message).split())
    print(f"furuta: warning: {text}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Run ``furuta ARGV``: check every input, then do the work; returns the exit code."""
    return _main(argv, work=True)


def check(argv: list[str]) -> int:
    """``furuta ARGV`` up to and including its checks, computing and writing nothing: 0 if the
    command would start, else 2 with the one-line error on stderr.  The parser is built once
    per process (parsing does not change it)."""
    return _main(argv, work=False, parser=_shared_parser())


@functools.cache
def _shared_parser() -> _Parser:
    return build_parser()


def _main(argv: list[str] | None, *, work: bool, parser: _Parser | None = None) -> int:
    parser = parser or build_parser()
    if work and sys.stderr.isatty():  # a person is waiting: say when a kernel compiles
        notify_compilations(sys.stderr)
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warning
            args = parser.parse_args(argv)
            if not getattr(args, "command", None):
                parser.print_help()
                return EXIT_USAGE
            check_repeats(args)
            args.argv = list(sys.argv[1:] if argv is None else argv)
            validate = getattr(args, "validate", None)
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                plan = validate(args) if validate is not None else None
            # the checks passed: their warnings now, one line each (not the libraries'
            # deprecation notices, which are for developers)
            for text in dict.fromkeys(" ".join(str(w.message).split()) for w in caught
                                      if not issubclass(w.category, _QUIET)):
                print(f"furuta: warning: {text}", file=sys.stderr)
            if not work:
                return 0
            return int((args.func(args) if validate is None else args.func(args, plan)) or 0)
    except CLIError as exc:
        msg = " ".join(str(exc).split())
        print(msg if msg.startswith("furuta") else f"furuta: error: {msg}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("furuta: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except MemoryError:
        print("furuta: error: out of memory: make the run smaller", file=sys.stderr)
        return EXIT_USAGE
    except Exception as exc:  # a bug: one line unless asked for the traceback
        if os.environ.get("FURUTA_DEBUG"):
            raise
        print(f"furuta: internal error: {type(exc).__name__}: {' '.join(str(exc).split())} "
              "(FURUTA_DEBUG=1 shows the traceback)", file=sys.stderr)
        return EXIT_INTERNAL
