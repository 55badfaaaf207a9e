"""``python -m landerd.cli ...``: the ``landerd`` command."""

import sys

from landerd.cli import main

sys.exit(main())
