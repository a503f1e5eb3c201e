"""How a refusal or a failed run reaches the user and the console.

A refusal (no usable object, a run in progress, a bad value) is a one-line
reason: poll() shows it on the greyed-out button and in the error of a
Python call (:func:`poll_allows`); execute() reports it.

A failure the user can cause and fix (bad input: ``ValueError``; a cloud too
large for memory: ``MemoryError``) is its one-line message, nothing more.
Anything else is a bug: the user still gets one line, never a traceback in
a report or a dead UI, and the traceback goes to the console (stderr), as
Blender's own add-ons do, so that it can be diagnosed. No bpy here: the
worker thread builds its Failure and the main thread reports it.
"""

from __future__ import annotations

import sys
import traceback
from typing import Optional

#: The exceptions that are the user's to fix: their message says how.
USER_ERRORS = (ValueError, MemoryError)
#: Appended to a bug's one-line report.
CONSOLE_HINT = " (traceback in the system console)"


def poll_allows(cls, reason: Optional[str]) -> bool:
    """poll()'s answer: True without a reason, else False with the reason set
    as the poll message."""
    if reason is None:
        return True
    cls.poll_message_set(reason)
    return False


class Failure:
    """A caught exception, as the user and the console see it.

    ``message``: one line (a user error's own text; a bug's type and text).
    ``trace``: a bug's formatted traceback, None for a user error.
    """

    def __init__(self, exc: BaseException):
        lines = str(exc).strip().splitlines()
        text = lines[0] if lines else ""
        self.trace: Optional[str] = None
        if isinstance(exc, USER_ERRORS):
            self.message = text or type(exc).__name__
        else:
            self.message = f"{type(exc).__name__}: {text}" if text else type(exc).__name__
            self.trace = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))

    def report(self, report, what: str) -> None:
        """``report({'ERROR'}, "<what>: <message>")``; a bug's traceback to stderr first."""
        if self.trace:
            sys.stderr.write(self.trace)
            sys.stderr.flush()
        report({"ERROR"}, f"{what}: {self.message}" + (CONSOLE_HINT if self.trace else ""))
