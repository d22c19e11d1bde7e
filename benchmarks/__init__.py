"""The benchmarks, installed as ``warp_spacebot.benchmarks`` (``spacebot bench``)."""
