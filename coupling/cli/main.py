"""The `gears` command line: one module per command, each adding its own parser.

Exit codes: 0 success, 2 bad input (scene, arguments), 1 failure (a run that stopped, a
failing test suite), 130 / 143 stopped by SIGINT / SIGTERM (coupling/interrupts.py).
"""
from __future__ import annotations

import argparse
import logging
import sys
import warnings

from coupling.cli import (bench, campbell, check, compare, demo, erp, export, measure,
                          modes, orders, run, scenes, study, sweep, test)
from coupling import interrupts
from coupling.cli.common import say
from coupling.errors import GearsError, SceneWarning
from housing.errors import HousingError
from rotor import stop

#: Commands without a time loop to stop between steps: a signal stops them at once (their
#: files are renamed into place only when complete).
STOP_AT_ONCE = ("modes", "export", "scenes", "check", "campbell", "orders", "erp")

#: The sub-commands in the order `gears --help` lists them.
COMMANDS = (check, run, demo, test, measure, compare, modes, export, bench, study, sweep,
            campbell, orders, erp, scenes)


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
    if getattr(args, "output", None) is not None and not str(args.output).strip():
        # An empty -o would fall back to the default folder: refuse it rather than write
        # somewhere the user did not name.
        say(f"gears: error: -o/--output: expected a folder or file name, got "
            f"{args.output!r}")
        return 2
    with warnings.catch_warnings(), \
            interrupts.handled(raise_at_once=args.command in STOP_AT_ONCE, say=say):
        warnings.simplefilter("always", SceneWarning)
        warnings.showwarning = _show_warning
        try:
            code = args.func(args)
        except (GearsError, HousingError) as exc:      # the housing stage has its own
            say(f"gears: {'stopped' if isinstance(exc, interrupts.GearsInterrupted) else 'error'}"
                f": {exc}")
            return exc.exit_code
        except stop.Interrupted as exc:
            # A time loop inside a study or a check stopped on request: the files the
            # command wrote before it are kept as they are.
            say(f"gears: {args.command}: {exc}; the files written before it are kept")
            return 128 + (exc.signal or 2)
        late = interrupts.pending_exit_code()
        if late is not None:
            # The signal came when no time loop was running (while writing, or between a
            # study's runs): the work finished, but the command still ends as stopped.
            say("gears: stopped by a signal after the work was written")
            return late
        return code


def _show_warning(message, category, filename, lineno, file=None, line=None):
    # Scene warnings are messages for the user, shown at once, without a source line.
    if issubclass(category, SceneWarning):
        say(f"gears: warning: {message}")
    else:
        say(warnings.formatwarning(message, category, filename, lineno, line).rstrip())


if __name__ == "__main__":
    sys.exit(main())
