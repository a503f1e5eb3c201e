"""A detection run in a worker thread, for the modal operator.

No bpy here: the worker gets a copy of the positions (made on the main
thread) and hands back what its function returns. The main thread polls
``fraction``, ``done`` and ``result``/``failure`` from its modal timer and
does every write to Blender data, and every report, itself. ``cancel()``
makes the function raise ``Cancelled`` at its next poll of ``cancel``, so
the thread ends soon after; the detector polls often enough for well within
half a second.
"""

from __future__ import annotations

import threading
import time
from typing import Optional

from .failures import Failure


class DetectionJob:
    """Runs ``detect(points, params, progress=, cancel=)`` once, in a daemon thread.

    points: (N, 3) float64 world positions (owned by the job). After
    ``done``: exactly one of ``result`` (what ``detect`` returned),
    ``failure`` (a :class:`Failure`: the one-line message for the user and,
    for a bug, the traceback for the console) or ``cancelled`` is set.
    """

    def __init__(self, points, params, detect, cancelled_type,
                 label: str = "Detecting sharp features"):
        self.label = label
        self.points = points
        self.params = params
        self._detect = detect
        self._cancelled_type = cancelled_type
        self._stop = threading.Event()
        self._finished = threading.Event()
        self.fraction = 0.0
        self.started = time.monotonic()
        self.result = None
        self.failure: Optional[Failure] = None
        self.cancelled = False
        self._thread = threading.Thread(target=self._run, name="sharp-features-detect", daemon=True)

    def start(self) -> "DetectionJob":
        self._thread.start()
        return self

    def _progress(self, fraction: float) -> None:
        self.fraction = fraction

    def _run(self) -> None:
        try:
            self.result = self._detect(self.points, self.params, progress=self._progress,
                                       cancel=self._stop.is_set)
            self.fraction = 1.0
        except self._cancelled_type:
            self.cancelled = True
        except Exception as exc:  # handed to the main thread, never a dead UI
            self.failure = Failure(exc)
        finally:
            self._finished.set()

    @property
    def done(self) -> bool:
        return self._finished.is_set()

    @property
    def elapsed(self) -> float:
        return time.monotonic() - self.started

    def cancel(self, wait: float = 0.5) -> bool:
        """Ask the worker to stop; True when it has ended within ``wait`` seconds."""
        self._stop.set()
        return self._finished.wait(wait)

    def wait(self, timeout: Optional[float] = None) -> bool:
        return self._finished.wait(timeout)

    def status_text(self) -> str:
        return (f"{self.label}: {100 * self.fraction:.0f} %, "
                f"{self.elapsed:.1f} s (Esc to cancel)")


class JobRegistry:
    """The runs in progress, by object name (one at a time per Blender session).

    Owned by the add-on between register() and unregister(); unregister
    cancels what is running, so no worker outlives the add-on.
    """

    def __init__(self):
        self._jobs: dict[str, DetectionJob] = {}

    def running(self) -> Optional[tuple[str, DetectionJob]]:
        """(object name, job) of the run in progress, or None."""
        return next(iter(self._jobs.items()), None)

    def add(self, name: str, job: DetectionJob) -> None:
        self._jobs[name] = job

    def remove(self, name: str) -> None:
        self._jobs.pop(name, None)

    def get(self, name: str) -> Optional[DetectionJob]:
        return self._jobs.get(name)

    def cancel_all(self) -> None:
        for job in self._jobs.values():
            job.cancel()
        self._jobs.clear()
