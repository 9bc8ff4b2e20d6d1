"""``python -m robolab.cli``: the robolab command."""

import sys

from robolab.cli import main

sys.exit(main())
