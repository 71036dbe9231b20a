"""SIGINT (Ctrl-C) and SIGTERM: stop the work cleanly and keep what it computed.

While a command runs inside :func:`handled`, the first signal asks the time loop to stop
after the step in progress (rotor.stop.request): the run then writes its results up to
that time, with ``"status": "interrupted"`` in summary.json, and the command exits
128 + the signal's number (130 for SIGINT, 143 for SIGTERM), as a shell expects. Work
outside a time loop that cannot be cut in the middle (the housing's FEniCSx stages, a
``raise_at_once`` command such as ``gears modes``) is stopped at once instead: its files
are written under temporary names and renamed when complete, so nothing half-written is
left. A second signal stops at once whatever runs.
"""
from __future__ import annotations

import contextlib
import signal
from typing import Optional

from coupling.errors import GearsRunError
from rotor import stop

NAMES = {signal.SIGINT: "SIGINT (Ctrl-C)", signal.SIGTERM: "SIGTERM"}


class GearsInterrupted(GearsRunError):
    """The work was stopped by a signal; ``exit_code`` 128 + its number. ``partial``, as
    for GearsRunError, holds what was computed up to then."""

    def __init__(self, message: str, signum: Optional[int] = None, partial=None):
        super().__init__(message, partial)
        self.signum = signum
        self.exit_code = 128 + (signum or signal.SIGINT)


def from_stop(exc: stop.Interrupted, what: str, partial=None) -> GearsInterrupted:
    """The GearsInterrupted of a time loop that stopped on request."""
    return GearsInterrupted(f"{what}: {exc}; the results up to then are written",
                            exc.signal, partial)


@contextlib.contextmanager
def handled(raise_at_once: bool = False, say=None):
    """Install the handlers for the duration of a command (main thread only)."""
    def on_signal(signum, frame):
        name = NAMES.get(signum, f"signal {signum}")
        if raise_at_once or stop.requested() is not None:
            raise GearsInterrupted(f"stopped by {name}", signum)
        stop.request(name, signum)
        if say is not None:
            say(f"gears: {name}: stopping after the current step and writing the results "
                "so far (again to stop at once)")

    previous = {s: signal.signal(s, on_signal) for s in NAMES}
    stop.clear()
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def pending_exit_code() -> Optional[int]:
    """128 + the signal of a stop request that no loop took (it came while the command
    was writing, or between runs), else None: the command still ends as interrupted."""
    if stop.requested() is None:
        return None
    return 128 + (stop.requested_signal() or signal.SIGINT)
