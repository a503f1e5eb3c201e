"""``python -m core``: the detector's command line (see core/cli.py).

Once the command is done, the process ends without tearing the interpreter
down: that teardown (the last garbage collection over numba's objects,
the kernels' machine code unloaded) took 0.25 to 0.45 s after every run,
measured on 100k points (0.15 s where a process only loads the kernels),
which a batch of many clouds pays per cloud. The output files are closed
by then; the exit handlers run (bench/child_peak.py reports the peak
memory from one) and the standard streams are flushed here. Where another
thread still works (the kernels' load, on a run that ended before it
needed them), the exit is the normal one, which waits for it.
"""

import atexit
import os
import sys
import threading

from .cli import main

code = main()
if threading.active_count() > 1:
    sys.exit(code)
atexit._run_exitfuncs()  # what the normal exit runs first; the teardown after it is skipped
try:
    sys.stdout.flush()
    sys.stderr.flush()
except (OSError, ValueError):  # a closed pipe: the normal exit reports nothing either
    sys.exit(code)
os._exit(code)
