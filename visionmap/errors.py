"""The project's base class for errors that bad input causes.

Every error that a user's file, setting or argument can cause derives from
:class:`InputError`: configs, click files, palettes, calibrations, grid
layouts, sweeps, traces, placements that do not fit.  Its message names the
file, the field or the line, and says what would be valid.  The command line
shows such an error as one line; any other exception is a bug in this
project, shown as "internal error" (with its traceback under ``-v``).

It is a ``ValueError``, so that code catching ``ValueError`` around an input
check still catches it.
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad input: a file, a setting or an argument that this project refuses."""


__all__ = ["InputError"]
