"""The package's user-error type (no heavy imports: the command line reads it before anything).

An exception that derives from :class:`UserError` is the user's to fix (a bad argument, a
missing or corrupt input file, a run folder of another config); ``spacebot`` prints it as one
line ``spacebot <cmd>: error: <message>`` and exits with code 2. Anything else is a bug and
keeps its traceback. The messages name the argument or file, the value and what is allowed.
"""

from __future__ import annotations

__all__ = ["UserError", "UsageError"]


class UserError(Exception):
    """Base of the errors that the user fixes (the CLI prints them without a traceback)."""


class UsageError(UserError, ValueError):
    """A command-line argument is invalid (raised before any work is done)."""
