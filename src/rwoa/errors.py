"""The library's own exception types.

Every check on user input raises :class:`InvalidInput` (a ``ValueError``) with a message
that names the field, the value it got and what is allowed. A computation whose inputs
were each accepted but whose result is not finite raises :class:`NonFiniteResult`.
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


class NonFiniteResult(RwoaError, ArithmeticError):
    """A result came out NaN or inf although every input was accepted on its own.

    Not an :class:`InvalidInput`: no single field is out of its allowed range, so the
    error cannot say what value would be allowed; it names the quantity that is not
    finite (``field``) and what produced it (``where``). The object that raised it kept
    its state (``WholeBodyController.step``: its reference and ``last`` are those of its
    last good step).
    """

    def __init__(self, field: str, where: str, detail: str) -> None:
        self.field = field
        self.where = where
        self.detail = detail
        super().__init__(f"{field}: not finite (NaN or inf) in {where}; {detail}")
