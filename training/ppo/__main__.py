"""``python -m warp_spacebot.training.ppo --task CartPole-v1 [--tiny]``."""

import sys

from warp_spacebot.training.ppo.runner import main

sys.exit(main())
