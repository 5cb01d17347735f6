"""Exceptions the CLI turns into one line on stderr and a non-zero exit code."""


class TdcrError(Exception):
    """Base for errors a user can act on; the message says what and how to fix it."""

    exit_code = 1


class UsageError(TdcrError):
    """Bad command-line input (unparsable number, wrong count of values, NaN)."""

    exit_code = 2


class RobotFileError(TdcrError):
    """A robot description that fails validation; the message names file and key."""

    exit_code = 2
