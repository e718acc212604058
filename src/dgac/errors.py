"""The one exception type for user errors.

The CLI prints a :class:`DgacError` as a single line and exits with status 2;
anything else is a bug and keeps its traceback.
"""

from __future__ import annotations


class DgacError(ValueError):
    """A user error: bad input, a missing file, inconsistent settings.

    The message must say what is wrong and how to fix it, in one line.
    """
