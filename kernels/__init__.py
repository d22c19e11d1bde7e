"""Warp kernels and @wp.func building blocks, installed as ``warp_spacebot.kernels``."""
