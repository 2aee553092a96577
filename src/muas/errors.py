"""Exceptions shared by every stage.

:class:`MuasInputError` is what a user sees: the command line turns it into one
message on stderr and exit code 2. Its text must name what is wrong and where
(file, trajectory, row), so no traceback is needed to act on it.
"""

from __future__ import annotations


class MuasError(Exception):
    """Base class of every error muas raises on purpose."""


class MuasInputError(MuasError, ValueError):
    """Bad input from the user: a file, a setting or a flag.

    The message is complete on its own, e.g.
    ``"flights.csv: trajectory 'A12', row 17: t=3.0 is not after t=3.0 (row 16)"``.
    """
