"""The one exception type for user errors, and the warning type for settings that will likely fail.

The CLI prints a :class:`DgacError` as a single line and exits with status 2;
anything else is a bug and keeps its traceback. It prints a :class:`DgacWarning`
as a single line too, and goes on.
"""

from __future__ import annotations


class DgacError(ValueError):
    """A user error: bad input, a missing file, inconsistent settings.

    The message must say what is wrong and how to fix it, in one line.
    """


class DgacWarning(UserWarning):
    """Settings that run but will likely waste the run; the message says why and what to set instead, in one line."""
