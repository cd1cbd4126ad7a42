"""One small exception hierarchy for user mistakes.

Every error a user can cause by a bad file, key, value or column is a
:class:`DiagbenchError`.  The CLI prints ``str(err)`` on one line and exits
with a non-zero code; nothing else is caught.
"""
from __future__ import annotations

import difflib

__all__ = [
    "DiagbenchError",
    "ConfigError",
    "UnitError",
    "ObservabilityError",
    "DataError",
    "ArgumentError",
    "closest",
    "one_line",
    "shown",
]


def one_line(text: str) -> str:
    r"""``text`` with every non-printable character (line breaks, control characters) written as an escape.

    A user's own text (a key, a unit, a file name) is echoed in messages; this keeps every message on
    one line whatever it holds.

    Parameters
    ----------
    text : str

    Returns
    -------
    str

    Examples
    --------
    >>> print(one_line("yaw" + chr(10) + "rate"))
    yaw\nrate
    """
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text)


class DiagbenchError(ValueError):
    """Base class of all user-facing errors (a ValueError); its message is always one line (:func:`one_line`)."""

    def __str__(self) -> str:
        return one_line(super().__str__())


class ConfigError(DiagbenchError):
    """A YAML file has an unknown key, a missing key or a bad value."""


class UnitError(ConfigError):
    """A quantity has a unit of the wrong dimension or an unknown unit."""


class ObservabilityError(DiagbenchError):
    """An observer pair (A, C_i) is not observable."""


class DataError(DiagbenchError):
    """A measurement file cannot be read as the canonical signals."""


class ArgumentError(ConfigError):
    """A bad argument of a library call.

    The message speaks of the argument (``names: give at least one parameter
    name``); the CLI, which knows which option fed the argument, reports it as
    that option (``--params: ...``).

    Parameters
    ----------
    argument : str
        Name of the function argument.
    message : str
        What is wrong and what was expected.
    """

    def __init__(self, argument: str, message: str):
        super().__init__(f"{argument}: {message}")
        self.argument = argument
        self.detail = message

    def as_option(self, options) -> str:
        """The message with the argument replaced by its CLI option.

        Parameters
        ----------
        options : mapping
            Argument name -> option (``{"names": "--params"}``); others are kept.

        Returns
        -------
        str
        """
        return one_line(f"{options.get(self.argument, self.argument)}: {self.detail}")


def closest(name: str, candidates) -> str:
    """Return ``" (did you mean 'x'?)"`` for the closest candidate, or ``""``.

    Parameters
    ----------
    name : str
        What the user wrote.
    candidates : iterable
        The valid names.

    Returns
    -------
    str
    """
    match = difflib.get_close_matches(str(name), [str(c) for c in candidates], n=1, cutoff=0.5)
    return f" (did you mean '{match[0]}'?)" if match else ""


def shown(value) -> str:
    """A value as an argument message shows it: its type and a short repr.

    Parameters
    ----------
    value : object
        What the user passed.

    Returns
    -------
    str
        ``"<type name> <repr>"``, the repr cut to 60 characters (``...`` at the end).

    Examples
    --------
    >>> shown(3)
    'int 3'
    """
    text = repr(value)
    return f"{type(value).__name__} {text if len(text) <= 60 else text[:57] + '...'}"
