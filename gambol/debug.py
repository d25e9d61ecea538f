"""`--debug` (or GAMBOL_DEBUG=1): whether errors show their tracebacks, and the one line they are otherwise.

Everything a user sees of an error is one line (what failed, where); the traceback is for the toolkit's developers
and for a user who asks for it. `gambol` sets GAMBOL_DEBUG for `--debug`, so the graph's nodes see it too.
"""

from __future__ import annotations

import os
import traceback


def debugging() -> bool:
    """`--debug` was given (gambol.cli's main() sets GAMBOL_DEBUG) or GAMBOL_DEBUG=1 is set."""
    return os.environ.get("GAMBOL_DEBUG", "") not in ("", "0")


def raised_at(exc: BaseException) -> str:
    """``FILE:LINE`` where ``exc`` was raised (its innermost frame), '' when it has no traceback."""
    frames = traceback.extract_tb(exc.__traceback__)
    return f"{frames[-1].filename}:{frames[-1].lineno}" if frames else ""


def one_line(exc: BaseException) -> str:
    """``Type: message (at FILE:LINE)``: an error as a user sees it, without the traceback."""
    msg = " ".join(str(exc).split())[:300]
    where = raised_at(exc)
    at = f" (at {where})" if where else ""
    return f"{type(exc).__name__}: {msg}{at}" if msg else f"{type(exc).__name__}{at}"
