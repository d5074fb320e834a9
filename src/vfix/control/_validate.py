"""Checks shared by the controllers and their params dataclasses (one message format)."""

from __future__ import annotations

from vfix.errors import InvalidInputError


def check_capsules(value: object, owner: str) -> None:
    """``value`` must be None (the whole arm) or a non-empty tuple/list of capsule names."""
    if value is None:
        return
    if not (isinstance(value, tuple | list) and value and all(isinstance(c, str) for c in value)):
        raise InvalidInputError(
            f"{owner}.capsules must be None (whole arm) or a tuple of capsule names, got {value!r}"
        )


def check_flag(value: object, what: str) -> None:
    """``value`` must be a bool (a string such as "no" would be truthy)."""
    if not isinstance(value, bool):
        raise InvalidInputError(f"{what} must be True or False, got {value!r}")


def capsule_indices(all_names: tuple[str, ...], wanted: tuple[str, ...] | None) -> list[int]:
    """Indices into ``all_names`` of the ``wanted`` capsules (None: every capsule).

    Raises:
        InvalidInputError: A wanted name is not a capsule of the robot.
    """
    wanted = all_names if wanted is None else wanted
    unknown = [c for c in wanted if c not in all_names]
    if unknown:
        raise InvalidInputError(f"unknown capsules {unknown}; the robot has {list(all_names)}")
    return [all_names.index(c) for c in wanted]
