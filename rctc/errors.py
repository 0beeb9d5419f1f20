"""Exceptions of rctc.

A mathematical outcome (a bound too large, an infeasible LMI, an inaccurate solver) is a *status*
on a result object, never an exception.  Exceptions are for bad input (:class:`InputError`,
a :class:`ValueError`) and for computations that broke (:class:`NumericalError`).
"""
from __future__ import annotations

__all__ = ["RctcError", "InputError", "ConfigError", "NumericalError"]


class RctcError(Exception):
    """Base class of every exception raised by rctc."""


class InputError(RctcError, ValueError):
    """Bad input: names the field, what was expected and what was received.

    Parameters
    ----------
    field : str
        Dotted path of the offending input, e.g. ``"gains.kv"`` or ``"links[1].mass"``.
    expected : str
        What a valid value looks like, e.g. ``"a positive finite number"``.
    received : object
        The value that was received (shown with ``repr``).
    hint : str, optional
        How to fix it.
    """

    def __init__(self, field: str, expected: str, received: object, hint: str | None = None):
        self.field = field
        self.expected = expected
        self.received = received
        self.hint = hint
        msg = f"{field}: expected {expected}; got {received!r}"
        if hint:
            msg += f". {hint}"
        super().__init__(msg)


class ConfigError(InputError):
    """Several input problems, reported at once (one per line)."""

    def __init__(self, problems: list[InputError]):
        if not problems:
            raise ValueError("ConfigError needs at least one problem")
        self.problems = list(problems)
        first = self.problems[0]
        RctcError.__init__(self, self._format())
        self.field, self.expected, self.received, self.hint = (
            first.field, first.expected, first.received, first.hint)

    def _format(self) -> str:
        lines = [str(p) for p in self.problems]
        if len(lines) == 1:
            return lines[0]
        head = f"{lines[0]} (and {len(lines) - 1} more problem{'s' if len(lines) > 2 else ''})"
        return "\n".join([head] + ["  - " + s for s in lines])

    def __str__(self) -> str:  # ValueError.__str__ would use args
        return self._format()


class NumericalError(RctcError, RuntimeError):
    """A computation broke (solver crash, NaN in a result); says what to try."""
