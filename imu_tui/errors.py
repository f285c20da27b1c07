"""Errors a user can fix, carried as values up to the command line.

``DataError`` means bad input data or an unusable resource (exit code 1);
``UsageError`` means options that do not fit together (exit code 2). Both carry
one line of text that names the file and line, or the option, at fault.
"""


class DataError(Exception):
    """Bad data or an unusable resource: exit code 1, one line on stderr."""

    @classmethod
    def at(cls, path: str, line: int | None, what: str) -> "DataError":
        """Build the ``file:line: what`` form (``file: what`` without a line)."""
        where = f"{path}:{line}" if line is not None else str(path)
        return cls(f"{where}: {what}")


class UsageError(Exception):
    """Options that do not fit together: exit code 2, one line on stderr."""
