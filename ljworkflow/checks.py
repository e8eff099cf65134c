"""Checks of user values at the public entry points: a value that is not a number is an
:class:`~ljworkflow.errors.InvalidInput` naming its field, not a bare TypeError from deep inside."""

from __future__ import annotations

from .errors import InvalidInput


def as_float(name: str, value) -> float:
    """``value`` as a float, else :class:`InvalidInput` naming ``name``.

    Parameters
    ----------
    name : str
        The field, as the user writes it.
    value : object

    Returns
    -------
    float
        Possibly NaN or infinite: range checks are the caller's.
    """
    try:
        return float(value)
    except (TypeError, ValueError):
        raise InvalidInput(name, value, "must be a number") from None
