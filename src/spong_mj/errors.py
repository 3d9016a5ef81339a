"""The package's error types (one place).

The library raises them; the command-line tools print an `InputError` as one
line and exit with status 2.  Anything else that escapes is a bug and keeps its
traceback.
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad user input: a value, file or option that the package refuses.

    The message names the bad value and what is allowed.
    """
