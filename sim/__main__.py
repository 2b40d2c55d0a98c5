"""``python -m sim``: the testbed command."""

import sys

try:
    from sim.cli import main
except KeyboardInterrupt:  # Ctrl-C while the command is still being imported
    print("testbed: interrupted", file=sys.stderr)
    sys.exit(130)

sys.exit(main())
