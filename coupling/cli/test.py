"""`gears test`: the test suite (pytest), and `gears scenes`: the built-in scenes."""
from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from coupling.cli.common import say
from coupling.errors import GearsInputError


def cmd_test(args) -> int:
    root = Path(__file__).resolve().parents[2]
    tests = root / "tests"
    if not tests.is_dir():
        raise GearsInputError(f"gears test: no test suite at {tests} (run it from a clone)")
    cmd = [sys.executable, "-m", "pytest", str(tests), *args.pytest_args]
    say("gears test: " + " ".join(cmd))
    code = subprocess.call(cmd, cwd=root)
    if code == 5:
        say("gears test: pytest collected no tests")
        return 1
    return 0 if code == 0 else 1


def add_parser(sub) -> None:
    """The `gears test` sub-command."""
    t = sub.add_parser("test", help="run the test suite",
                       description="Run the whole test suite (pytest); extra arguments go "
                                   "to pytest.")
    t.add_argument("pytest_args", nargs=argparse.REMAINDER, help="arguments for pytest")
    t.set_defaults(func=cmd_test)
