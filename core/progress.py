"""Progress reports and cancellation for long runs.

The detector calls :meth:`Progress.tick` from inside its block loops. The
user's cancel check is polled at most every ``poll_seconds`` of work (and so
well within the 0.2 s the API promises), and progress is reported as a
fraction in [0, 1] that never goes backwards.
"""

from __future__ import annotations

import threading
import time
from typing import Callable, Optional


class Cancelled(Exception):
    """The caller's cancel check asked the run to stop; nothing is returned."""


class Progress:
    def __init__(self, callback: Optional[Callable[[float], None]] = None,
                 cancel: Optional[Callable[[], bool]] = None,
                 poll_seconds: float = 0.05):
        self._callback = callback
        self._cancel = cancel
        self._poll = poll_seconds
        self._last = time.monotonic()
        self._done = 0.0
        self._span = (0.0, 1.0)

    def stage(self, start: float, end: float) -> None:
        """The next ticks' fractions are mapped into [start, end] of the whole run."""
        self._span = (start, end)
        self.tick(0.0, force=True)

    @property
    def span(self) -> tuple[float, float]:
        """The current stage's [start, end] of the whole run."""
        return self._span

    def tick(self, fraction: float = 0.0, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last < self._poll:
            return
        self._last = now
        if self._cancel is not None and self._cancel():
            raise Cancelled("cancelled by the caller")
        if self._callback is not None:
            a, b = self._span
            done = a + (b - a) * min(max(fraction, 0.0), 1.0)
            if done > self._done:
                self._done = done
            self._callback(self._done)

    def call(self, fn: Callable, *args, **kwargs):
        """fn(*args, **kwargs), run on a helper thread while this one keeps
        ticking: for single library calls that take longer than a poll (a
        kd-tree build, a sort of a million rows) and release the GIL. On a
        cancel the helper's result is dropped when it ends; nothing waits."""
        return call_polling(lambda: fn(*args, **kwargs), self.tick, self._poll)

    def finish(self) -> None:
        self._span = (1.0, 1.0)
        self.tick(1.0, force=True)


def call_polling(fn: Callable, tick: Callable[[], None], poll: float):
    """fn(), run on a helper thread while this one calls ``tick`` every
    ``poll`` seconds until it ends; returns its result or raises its error.
    A tick that raises (a cancel) leaves the helper to finish on its own."""
    box: dict = {}

    def target():
        try:
            box["value"] = fn()
        except BaseException as exc:  # handed to the caller below
            box["error"] = exc

    helper = threading.Thread(target=target, name="sharp-features-call", daemon=True)
    helper.start()
    while helper.is_alive():
        helper.join(poll)
        tick()
    if "error" in box:
        raise box["error"]
    return box["value"]
