"""``python -m sim``: the testbed command."""

import sys

from sim.cli import main

sys.exit(main())
