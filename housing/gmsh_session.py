"""The gmsh API for a block of work (re-entrant), and OpenCASCADE's translators kept quiet.
"""
from __future__ import annotations

import contextlib
import logging
import os
import signal
import sys



log = logging.getLogger(__name__)


# ----------------------------------------------------------------------------- gmsh session
_depth = 0


@contextlib.contextmanager
def gmsh_session():
    """An initialized gmsh API for the block (re-entrant: nested blocks share it).

    gmsh sets SIGINT to its default action when imported (so that Ctrl-C stops a long mesh);
    the previous handler is put back when the outermost block ends.
    """
    global _depth
    old = signal.getsignal(signal.SIGINT)
    import gmsh

    if _depth == 0:
        gmsh.initialize([], readConfigFiles=False)
        gmsh.option.setNumber("General.Terminal", 1 if log.isEnabledFor(logging.DEBUG) else 0)
    _depth += 1
    try:
        yield gmsh
    finally:
        _depth -= 1
        if _depth == 0:
            gmsh.finalize()
            with contextlib.suppress(ValueError, TypeError):   # not the main thread
                signal.signal(signal.SIGINT, old)


@contextlib.contextmanager
def quiet_stdout():
    """OpenCASCADE's STEP/IGES translators write to file descriptor 1 whatever gmsh's
    General.Terminal says: point fd 1 at /dev/null meanwhile."""
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:             # no fd 1 (embedded interpreter): nothing to silence
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    try:
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)
