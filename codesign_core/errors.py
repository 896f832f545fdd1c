"""The one exception class for bad input. It imports nothing of the project, so every module may raise it.

:class:`InputError` means the user can fix it: a configuration value, a command-line argument, a file or folder
they named. ``codesign`` prints its message as one ``error:`` line and exits with code 2, having created and
changed nothing. Any other exception, a ``ValueError`` included, is a failure of the program: exit code 1, its
traceback in a log file.
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad input from the user (exit code 2); the message is one line that names what to change."""
