"""The `gears` command line: one module per command, each adding its own parser.

Exit codes: 0 success, 2 bad input (scene, arguments), 1 failure (a run that stopped, a
failing test suite).
"""
from __future__ import annotations

import argparse
import logging
import sys
import warnings

from coupling.cli import (bench, check, compare, demo, export, measure, modes, run, scenes,
                          study, test)
from coupling.cli.common import say
from coupling.errors import GearsError, SceneWarning
from housing.errors import HousingError

#: The sub-commands in the order `gears --help` lists them.
COMMANDS = (check, run, demo, test, measure, compare, modes, export, bench, study, scenes)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="gears",
        description="GEARS: contact-impact dynamics of geared rotor systems (shafts, gears "
                    "with backlash, bearings, motor, modal housing).")
    p.add_argument("-v", "--verbose", action="store_true", help="show debug logging")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for command in COMMANDS:
        command.add_parser(sub)
    return p


def main(argv=None) -> int:
    p = parser()
    try:
        args, unknown = p.parse_known_args(argv)
        if unknown and getattr(args, "command", None) == "test":
            args.pytest_args = unknown + args.pytest_args     # `gears test -q -k name`
        elif unknown:
            p.error(f"unrecognized arguments: {' '.join(unknown)}")
    except SystemExit as exc:        # argparse: 2 for bad arguments, 0 for --help
        return int(exc.code or 0)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    if args.command is None:
        p.print_help()
        return 2
    with warnings.catch_warnings():
        warnings.simplefilter("always", SceneWarning)
        warnings.showwarning = _show_warning
        try:
            return args.func(args)
        except (GearsError, HousingError) as exc:      # the housing stage has its own
            say(f"gears: error: {exc}")
            return exc.exit_code


def _show_warning(message, category, filename, lineno, file=None, line=None):
    # Scene warnings are messages for the user, shown at once, without a source line.
    if issubclass(category, SceneWarning):
        say(f"gears: warning: {message}")
    else:
        say(warnings.formatwarning(message, category, filename, lineno, line).rstrip())


if __name__ == "__main__":
    sys.exit(main())
