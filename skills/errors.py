"""The one exception family for bad input: a file, a parameter or a payload that the
project's own code refuses, with a message that names the problem.

Every module's own error (``CatalogueError``, ``DatasetError``, ``MissionError``, ...)
derives from :class:`InputError`; the command line answers it with exit status 2 and one
line, while any other exception is a bug and keeps its traceback.
"""

from __future__ import annotations


class InputError(ValueError):
    """Input the project refuses; the message says what and where."""
