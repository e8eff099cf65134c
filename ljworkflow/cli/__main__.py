"""``python -m ljworkflow.cli`` == ``ljw``."""

import sys

from . import main

sys.exit(main())
