"""Training runners and entrypoints, installed as ``warp_spacebot.training``."""
