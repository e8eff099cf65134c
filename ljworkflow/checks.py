"""Checks of user values at the public entry points: a value that is not a number is an
:class:`~ljworkflow.errors.InvalidInput` naming its field, not a bare TypeError from deep inside."""

from __future__ import annotations

import math

import numpy as np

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


def finite(name: str, value, allowed: str = "must be a finite number") -> float:
    """``value`` as a finite float, else :class:`InvalidInput` naming ``name`` with ``allowed``."""
    v = as_float(name, value)
    if not math.isfinite(v):
        raise InvalidInput(name, value, allowed)
    return v


def positive(name: str, value, allowed: str = "must be a finite number > 0") -> float:
    """``value`` as a finite float > 0, else :class:`InvalidInput` naming ``name`` with ``allowed``."""
    v = as_float(name, value)
    if not (math.isfinite(v) and v > 0):
        raise InvalidInput(name, value, allowed)
    return v


def integer(name: str, value, minimum: int, allowed: str | None = None) -> int:
    """``value`` as an int >= ``minimum`` (an integral float is taken), else :class:`InvalidInput`."""
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, bool)
    if not ok and isinstance(value, (float, np.floating)) and float(value).is_integer():
        value, ok = int(value), True
    if not ok or value < minimum:
        raise InvalidInput(name, value, allowed or f"an integer >= {minimum}")
    return int(value)
