"""A TOML table being read: typed getters whose errors name the file and the key path."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

from vfix.errors import InvalidInputError, ScenarioError
from vfix.scenarios.bounds import control_character, range_text, within

T = TypeVar("T")

NUMBER = (int, float)
_TYPE_NAMES = {str: "a string", int: "an integer", bool: "true/false", list: "an array"}


def _holds_bool(value: Any) -> bool:
    """``value`` (nested lists) holds a ``bool`` anywhere (a loop: no recursion limit)."""
    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, bool):
            return True
        if isinstance(v, list):
            stack.extend(v)
    return False


class TomlTable:
    """A TOML table being read: typed getters that name the key path on errors."""

    def __init__(self, data: Any, where: str, file: str) -> None:
        if not isinstance(data, dict):
            raise ScenarioError(f"{file}: {where or 'the file'} must be a table, got {data!r}")
        self.data, self.where, self.file, self.used = data, where, file, set()

    def key_path(self, key: str) -> str:
        """Dotted path of ``key`` from the file's top, e.g. ``controller.gain``."""
        return f"{self.where}.{key}" if self.where else key

    def error(self, key: str, expected: str, value: Any = None) -> ScenarioError:
        """A ScenarioError (returned, not raised) naming the file, the key path, what was
        expected and, unless ``value`` is None, what was found.
        """
        got = "" if value is None else f", got {value!r}"
        return ScenarioError(f"{self.file}: {self.key_path(key)}: expected {expected}{got}")

    def not_applicable(self, key: str, why: str) -> ScenarioError:
        """A ScenarioError (returned, not raised) saying ``key`` is present but does not
        apply here (it would be silently ignored) and ``why``.
        """
        return ScenarioError(f"{self.file}: {self.key_path(key)}: does not apply here: {why}")

    def get(self, key: str, kind: Any, default: Any = None, *, required: bool = False) -> Any:
        """The value of ``key``, of type ``kind`` (a type or a tuple of types; booleans only
        for ``bool``; :data:`NUMBER` gives a float), or ``default`` if absent. Marks the
        key read.

        Raises:
            ScenarioError: The key is absent and ``required``, or its value has another type.
        """
        self.used.add(key)
        if key not in self.data:
            if required:
                raise ScenarioError(f"{self.file}: missing required key {self.key_path(key)!r}")
            return default
        value = self.data[key]
        is_bool = isinstance(value, bool)
        if (is_bool and kind is not bool) or not isinstance(value, kind):
            names = kind if isinstance(kind, tuple) else (kind,)
            expected = "a number" if kind is NUMBER else _TYPE_NAMES.get(names[0], str(kind))
            raise self.error(key, expected, value)
        return float(value) if kind is NUMBER else value

    def name(self, key: str, default: str | None = None) -> str:
        """A non-empty string without control characters
        (:func:`~vfix.scenarios.bounds.control_character`); required if ``default`` is None.

        Raises:
            ScenarioError: Missing, not a string, empty, or holding a control character
                (named).
        """
        value = self.get(key, str, default, required=default is None)
        bad = control_character(value)
        if bad is not None:
            raise self.error(
                key, f"a name without control characters, got {value!r} (holding {bad!r})"
            )
        if not value.strip():
            raise self.error(key, f"a non-empty name, got {value!r}")
        return value

    def positive(self, key: str, default: float | None = None, *, zero_ok: bool = False) -> float:
        """A finite number > 0 (>= 0 with ``zero_ok``) as a float; required if ``default``
        is None.

        Raises:
            ScenarioError: Missing, not a number, not finite or out of range.
        """
        value = self.get(key, NUMBER, default, required=default is None)
        if not (np.isfinite(value) and (value >= 0 if zero_ok else value > 0)):
            raise self.error(key, "a number >= 0" if zero_ok else "a number > 0", value)
        return value

    def bounded(self, key: str, value: float, lo: float, hi: float, unit: str = "") -> float:
        """``value``, already read from ``key``, if it is in ``[lo, hi]``
        (:mod:`vfix.scenarios.bounds`).

        Raises:
            ScenarioError: Out of range, naming the key and the range.
        """
        if not within(value, lo, hi):
            raise self.error(key, range_text(lo, hi, unit=unit), value)
        return value

    def number(self, key: str, lo: float, hi: float, default: float | None = None) -> float:
        """A number in ``[lo, hi]`` as a float; required if ``default`` is None.

        Raises:
            ScenarioError: Missing, not a number or out of range (NaN is).
        """
        return self.bounded(key, self.get(key, NUMBER, default, required=default is None), lo, hi)

    def integer(self, key: str, lo: int, hi: int, default: int | None = None) -> int:
        """An integer in ``[lo, hi]``; required if ``default`` is None.

        Raises:
            ScenarioError: Missing, not an integer or out of range.
        """
        value = self.get(key, int, default, required=default is None)
        if not lo <= value <= hi:
            raise self.error(key, f"an integer in [{lo}, {hi}]", value)
        return value

    def array(
        self,
        key: str,
        shape: tuple[int | None, ...],
        default: Any = None,
        *,
        lo: float = -math.inf,
        hi: float = math.inf,
    ) -> Any:
        """A non-empty float array of finite numbers with ``shape`` (None: any length along
        that axis), each in ``[lo, hi]``, or ``default`` if absent; required if ``default``
        is None.

        Raises:
            ScenarioError: Missing, not an array, or of another shape, or not finite, or an
                entry out of range.
        """
        value = self.get(key, list, default, required=default is None)
        if value is default:
            return default
        if _holds_bool(value):  # np.asarray(dtype=float) reads true as 1.0
            raise self.error(key, "an array of numbers, not true/false", value)
        try:
            a = np.asarray(value, dtype=float)
        except (TypeError, ValueError, OverflowError):  # OverflowError: an int beyond 1e308
            a = np.empty(0)
        ok = a.ndim == len(shape) and all(
            n is None or n == m for n, m in zip(shape, a.shape, strict=False)
        )
        dims = "x".join("N" if n is None else str(n) for n in shape)
        if not (ok and a.size and np.all(np.isfinite(a))):
            raise self.error(key, f"a {dims} array of finite numbers", value)
        if not (np.all(a >= lo) and np.all(a <= hi)):
            bad = a[(a < lo) | (a > hi)][0]
            expected = f"a {dims} array of entries in [{lo:g}, {hi:g}]"
            raise self.error(key, f"{expected}, got an entry {bad:g} in {value!r}")
        return a

    def table(self, key: str) -> TomlTable:
        """The sub-table ``key`` (an empty one if absent), marked read."""
        self.used.add(key)
        return TomlTable(self.data.get(key, {}), self.key_path(key), self.file)

    def tables(self, key: str) -> list[TomlTable]:
        """The array of tables ``key`` (``[[key]]``; empty if absent), marked read.

        Raises:
            ScenarioError: ``key`` is not an array (or an item not a table).
        """
        self.used.add(key)
        items = self.data.get(key, [])
        if not isinstance(items, list):
            raise self.error(key, "an array of tables ([[...]])", items)
        return [TomlTable(t, f"{self.key_path(key)}[{i}]", self.file) for i, t in enumerate(items)]

    def build(self, make: Callable[..., T], **kwargs: Any) -> T:
        """:meth:`finish`, then ``make(**kwargs)``, its validation errors as a
        ScenarioError naming the file and this table.
        """
        self.finish()
        try:
            return make(**kwargs)
        except (InvalidInputError, ScenarioError) as e:
            raise ScenarioError(f"{self.file}: {self.where}: {e}") from e

    def finish(self, allowed_extra: tuple[str, ...] = ()) -> None:
        """Raise on keys nobody read (a typo would otherwise be silently ignored)."""
        unknown = sorted(set(self.data) - self.used - set(allowed_extra))
        if unknown:
            raise ScenarioError(
                f"{self.file}: unknown key {self.key_path(unknown[0])!r}; "
                f"known keys here: {sorted(self.used | set(allowed_extra))}"
            )
