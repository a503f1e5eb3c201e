"""``python -m core``: the detector's command line (see core/cli.py)."""

import sys

from .cli import main

sys.exit(main())
