"""Checks of numbers given by a caller: a parameter object's numeric fields, 3-vectors
(one message each).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
from numpy.typing import NDArray

from vfix.errors import InvalidInputError, VfixError


def is_real(value: object) -> bool:
    """A Python or NumPy int or float; ``bool`` is not a number here (``True`` is no gain)."""
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)


def is_count(value: object) -> bool:
    """A Python or NumPy int, not a ``bool``."""
    return isinstance(value, int | np.integer) and not isinstance(value, bool)


def is_finite_real(value: object) -> bool:
    """:func:`is_real` and finite."""
    return is_real(value) and math.isfinite(value)


def check_numbers(
    obj: object,
    owner: str,
    *,
    positive: Iterable[str] = (),
    non_negative: Iterable[str] = (),
    error: type[VfixError] = InvalidInputError,
) -> None:
    """Each field of ``obj`` named in ``positive`` must be a finite real > 0, each in
    ``non_negative`` one >= 0; otherwise ``error`` naming ``owner.field`` and the value.
    """
    positive = tuple(positive)
    for name in (*positive, *non_negative):
        value = getattr(obj, name)
        strict = name in positive
        if not (is_real(value) and math.isfinite(value) and (value > 0 if strict else value >= 0)):
            sign = "> 0" if strict else ">= 0"
            raise error(f"{owner}.{name} must be a finite number {sign}, got {value!r}")


def real_array(value: object, what: str) -> NDArray[np.float64]:
    """``value`` as a new float64 array of its own shape.

    Raises:
        InvalidInputError: ``value`` is ragged, or holds bools, complex numbers or strings
            (also as items of an object array): a cast would silently turn them into 1.0,
            drop the imaginary part, or parse the text.
    """
    try:
        raw = np.asarray(value)
        if raw.dtype.kind not in "fiuO":
            raise TypeError(f"dtype {raw.dtype} is not a real number type")
        for item in raw.flat if raw.dtype.kind == "O" else ():
            if not is_real(item):
                raise TypeError(f"{item!r} is not a real number")
        return raw.astype(np.float64)
    except (TypeError, ValueError, OverflowError) as e:  # ragged rows, ints beyond float
        raise InvalidInputError(f"{what} must be an array of real numbers: {e}") from e


def finite_vector(
    value: object, what: str, unit: str = "m", *, error: type[VfixError] = InvalidInputError
) -> NDArray[np.float64]:
    """``value`` as a new float (3,) array, or ``error`` saying ``what`` must be 3 finite
    numbers [``unit``].
    """
    try:
        v = real_array(value, what)  # not dtype=float: that reads True as 1, "0.3" as 0.3
    except InvalidInputError:
        v = np.empty(0)
    # math.isfinite on the three floats: np.all(np.isfinite(v)) costs ~4 µs, this ~0.3.
    if v.shape != (3,) or not all(map(math.isfinite, v.tolist())):
        units = f" [{unit}]" if unit else ""
        raise error(f"{what} must be 3 finite numbers{units}, got {value!r}")
    return v
