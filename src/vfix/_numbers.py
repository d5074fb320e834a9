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


def finite_vector(
    value: object, what: str, unit: str = "m", *, error: type[VfixError] = InvalidInputError
) -> NDArray[np.float64]:
    """``value`` as a new float (3,) array, or ``error`` saying ``what`` must be 3 finite
    numbers [``unit``].
    """
    try:
        v = np.array(value)  # not dtype=float: that reads True as 1 and "0.3" as 0.3
        v = v.astype(float) if v.dtype.kind in "fiu" else np.empty(0)
    except (TypeError, ValueError):
        v = np.empty(0)
    # math.isfinite on the three floats: np.all(np.isfinite(v)) costs ~4 µs, this ~0.3.
    if v.shape != (3,) or not all(map(math.isfinite, v.tolist())):
        units = f" [{unit}]" if unit else ""
        raise error(f"{what} must be 3 finite numbers{units}, got {value!r}")
    return v
