"""Errors a user can cause, and how the CLI reports them.

A :class:`UserError` is something the person running smallctl can fix (a bad option, a
missing file, an unknown env id). The CLI prints its one-line message and exits with code 2;
any other exception is an internal error and exits with code 1.
"""

from __future__ import annotations


class UserError(Exception):
    """A problem the user can fix: the message says what is wrong, the hint how to fix it."""

    exit_code = 2

    def __init__(self, message: str, hint: str | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.hint = hint

    def __str__(self) -> str:
        return f"{self.message} ({self.hint})" if self.hint else self.message


class ArtifactError(UserError):
    """An artifact is missing, corrupt, or was written by an incompatible version."""


class ConfigError(UserError):
    """An option, config file or constraint file is malformed."""


class ModelError(UserError):
    """A language model could not be loaded, reached, or gave an unusable answer."""


def first_line(error: BaseException) -> str:
    """The first line of ``error``'s message, or its type's name when it has none: a third-party
    failure reduced to what a one-line UserError can quote."""
    return str(error).splitlines()[0] if str(error) else type(error).__name__
