"""The ``rig`` command line. Each sub-command lives in its own module ``rig/cmd_<name>.py``
exposing ``NAME``, ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``; modules
listed in :data:`COMMAND_MODULES` that do not exist yet are skipped. Sub-command modules
import their heavy dependencies inside ``run`` so that ``rig --help`` stays fast.

Exit status: 0 done; 1 session aborted (fault, limit, interrupt); 2 bad input, with one
line on stderr naming the key or file and the reason.
"""
from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys

COMMAND_MODULES = [
    "rig.cmd_run",
    "rig.cmd_analyze",
    "rig.cmd_model",
    "rig.cmd_reproduce",
    "rig.cmd_excitation",
    "rig.cmd_view",
    "rig.cmd_devices",
    "rig.cmd_check",
    "rig.cmd_identify",
    "rig.cmd_sim",
    "rig.cmd_recover",
]

EXIT_OK, EXIT_ABORTED, EXIT_BAD_INPUT = 0, 1, 2


class UsageError(Exception):
    """Bad input detected by a command; message is the one line shown."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse's own status too)
        sys.stderr.write(f"rig: error: {message}\n")
        raise SystemExit(EXIT_BAD_INPUT)


def _commands():
    found = []
    for name in COMMAND_MODULES:
        try:
            found.append(importlib.import_module(name))
        except ModuleNotFoundError as exc:
            if exc.name != name:
                raise
    return found


def _add_verbosity(p: argparse.ArgumentParser) -> None:
    """``--quiet`` / ``--verbose``, the same on every command (rig.progress holds the choice)."""
    group = p.add_mutually_exclusive_group()
    group.add_argument("-q", "--quiet", action="store_true",
                       help="print only errors: no progress, no result lines on stdout")
    group.add_argument("-v", "--verbose", action="store_true",
                       help="also print the details: every session event, every file written, every warning")


def _invoked(argv: list[str] | None) -> str | None:
    """The sub-command named on the command line (the first word that is not an option)."""
    return next((a for a in argv if not a.startswith("-")), None) if argv is not None else None


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The ``rig`` parser. Given the command line, only the invoked sub-command gets its
    arguments (``add_arguments`` of some commands imports the models); the others are listed
    by name and help alone, which is all ``rig --help`` shows."""
    from rig import __version__

    parser = _Parser(prog="rig", description="Scale-model rail vehicle test rig: sessions, models, analysis.")
    parser.add_argument("--version", action="version", version=f"rig {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    invoked = _invoked(argv)
    for module in _commands():
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        if argv is None or module.NAME == invoked:
            module.add_arguments(p)
            _add_verbosity(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    from rig.config import ConfigError

    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return EXIT_BAD_INPUT
    from rig import progress

    progress.set_verbosity(-1 if args.quiet else (1 if args.verbose else 0))
    try:
        if args.quiet:
            with open(os.devnull, "w") as null, contextlib.redirect_stdout(null):
                return int(args._run(args) or 0)
        return int(args._run(args) or 0)
    except (ConfigError, UsageError) as exc:
        sys.stderr.write(f"rig {args.command}: {exc}\n")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        sys.stderr.write(f"rig {args.command}: interrupted\n")
        return EXIT_ABORTED


#: set by :func:`exit_without_teardown`; read by :func:`entry` only (in-process callers of main are unaffected)
_SKIP_TEARDOWN = False


def exit_without_teardown() -> None:
    """For a command whose files are all written and closed when it returns: :func:`entry` then
    ends the process with ``os._exit`` after flushing stdout and stderr, skipping the
    interpreter's teardown of scipy and matplotlib (0.5-1 s of CPU on this machine)."""
    global _SKIP_TEARDOWN
    _SKIP_TEARDOWN = True


def entry() -> None:
    try:
        code = main()
        sys.stdout.flush()
        if _SKIP_TEARDOWN:
            sys.stderr.flush()
            os._exit(code)
    except BrokenPipeError:
        # The reader went away (`rig excitation | head`): stop writing, say nothing, and keep
        # the interpreter's final flush from complaining about the closed pipe.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        code = EXIT_OK
    sys.exit(code)


if __name__ == "__main__":
    entry()
