"""Shared test setup: quiet Warp; helpers live in tests_support.py (importable by tests).

``wp.config.verify_autograd_array_access`` is not switched on here: with it Warp recompiles
every module on every run (no kernel cache), which would cost minutes per test session. One
test (tests/dynamics/test_autograd.py) runs taped steps with it on, in a subprocess.
"""

import warp as wp

wp.config.quiet = True
