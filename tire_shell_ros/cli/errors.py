"""The one exception type the CLI turns into a clean message and exit code 2."""


class CliError(Exception):
    """A user-facing error: bad arguments, unreadable files, impossible requests."""
