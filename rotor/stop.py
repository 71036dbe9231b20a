"""A request to stop the time loop cleanly: set by the command line's SIGINT/SIGTERM
handlers (coupling/cli/interrupts.py), read by both engines between steps (the Python loop
after every step, the compiled kernel between its wall-time budgets of at most 0.5 s).

The loop that sees the request raises :class:`Interrupted` with the time reached and what
was computed so far attached (``stats``, and the native engine's ``recording``), so that
the caller writes the results up to then. Plain module state: one process runs one loop
at a time.
"""
from __future__ import annotations

from typing import Optional

_reason: Optional[str] = None
_signal: Optional[int] = None


class Interrupted(Exception):
    """The run was asked to stop at t [s]; ``reason`` says by what (e.g. "SIGINT"),
    ``signal`` the signal's number (None when not a signal). Not an IntegrationError:
    loops that go on past a failed run (sweeps, studies) must not go on past a stop."""

    def __init__(self, t: float, reason: str, signal: Optional[int] = None):
        super().__init__(f"interrupted at t = {t:.6g} s by {reason}")
        self.t, self.reason, self.signal = t, reason, signal
        self.stats = None
        self.recording = None


def request(reason: str, signal: Optional[int] = None) -> None:
    """Ask the running loop to stop after its current step."""
    global _reason, _signal
    _reason, _signal = reason, signal


def requested() -> Optional[str]:
    """The reason of a pending stop request, or None."""
    return _reason


def requested_signal() -> Optional[int]:
    """The signal number of a pending stop request (None: none, or not a signal)."""
    return _signal


def clear() -> None:
    global _reason, _signal
    _reason, _signal = None, None


def check(t: float) -> None:
    """Raise Interrupted at t [s] when a stop was requested."""
    if _reason is not None:
        raise Interrupted(t, _reason, _signal)
