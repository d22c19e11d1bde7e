"""``python -m warp_spacebot.cli ...``: the ``spacebot`` command line."""

import sys

from warp_spacebot.cli import main

sys.exit(main())
