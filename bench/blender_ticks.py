"""UI responsiveness during a run in Blender, with the bpy module: the gaps
between modal timer ticks, the progress they show, and how fast Esc stops.

Headless Blender fires no timers, so this drives the operator's modal state
machine (operators.modal.ModalRun) the way Blender's event loop would: a
TIMER event every 0.1 s on the main thread while the worker runs. A gap
much longer than 0.1 s is time the main thread (the UI) was blocked, e.g.
by the worker holding the GIL. Then it starts a second run and presses Esc.

    .venv/bin/python bench/blender_ticks.py [POINTS]     (default 1,000,000)
"""

import os
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:0] = [REPO, os.path.join(REPO, "tests")]

from tools.blender_harness import install_from_source, use_temporary_resources  # noqa: E402

# The installed extension, removed at exit (after Blender's own exit handlers).
RESOURCES = use_temporary_resources("sharp-features-ticks-")

import bpy  # noqa: E402
import numpy as np  # noqa: E402
from speed import cloud  # noqa: E402

from blender_scenes import cloud_object, detector_props, event  # noqa: E402


def main() -> int:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 1_000_000
    addon = sys.modules[install_from_source(RESOURCES)]
    detect = addon.operators.detect
    bpy.ops.wm.read_homefile(use_empty=True)
    points, _ = cloud(n)
    cloud_object(bpy, "Scan", points)
    reports = []
    t0 = time.perf_counter()
    prepared, reason = detect.prepare(bpy.context, detector_props())
    prepare_s = time.perf_counter() - t0
    run = detect.detection_run(prepared, lambda kinds, text: reports.append(text))
    run.start(bpy.context)
    ticks, fractions, handle_s = [time.perf_counter()], [], []
    status = {"PASS_THROUGH"}
    while status == {"PASS_THROUGH"}:
        time.sleep(0.1)
        a = time.perf_counter()
        status = run.handle(bpy.context, event("TIMER"))
        b = time.perf_counter()
        ticks.append(b)
        handle_s.append(b - a)
        fractions.append(run.job.fraction)
    gaps = np.diff(ticks) - 0.1
    steps = np.diff(fractions)
    print(f"points {len(points)}; prepare (copy positions) {prepare_s:.2f} s; run {ticks[-1] - ticks[0]:.1f} s, "
          f"{len(gaps)} ticks; {status}")
    print(f"main thread blocked per tick beyond the 0.1 s sleep: median {np.median(gaps) * 1e3:.0f} ms, "
          f"p99 {np.percentile(gaps, 99) * 1e3:.0f} ms, max {gaps.max() * 1e3:.0f} ms "
          f"(last tick, which writes the results: {handle_s[-1]:.2f} s)")
    print(f"progress: {len(set(np.round(fractions, 3)))} distinct values; largest step "
          f"{100 * steps.max():.1f} %")
    run2 = detect.detection_run(detect.prepare(bpy.context, detector_props())[0], lambda kinds, text: None)
    run2.start(bpy.context)
    time.sleep(1.0)
    t = time.perf_counter()
    run2.handle(bpy.context, event("ESC", "PRESS"))
    stopped = time.perf_counter() - t
    print(f"Esc after 1 s: worker ended in {stopped:.3f} s (done: {run2.job.done})")
    print(reports[-1] if reports else "")
    return 0


if __name__ == "__main__":
    sys.exit(main())
