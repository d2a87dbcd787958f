"""The library's own exception types.

Every check on user input raises :class:`InvalidInput` (a ``ValueError``) with a message
that names the field, the value it got and what is allowed.
"""

from __future__ import annotations

from typing import Any


class RwoaError(Exception):
    """Base class of every error raised by rwoa."""


class InvalidInput(RwoaError, ValueError):
    """A parameter or an input array is malformed or out of range."""

    def __init__(self, field: str, value: Any, allowed: str) -> None:
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field}: got {value!r}; allowed: {allowed}")
