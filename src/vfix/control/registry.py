"""Controllers by name: the one place the CLI, the simulator and the benchmarks build them.

=============  =====================================================================
name           controller
=============  =====================================================================
``qp``         :class:`QPFilter`, every capsule of the arm against every fixture, RCM
``qp-tip``     :class:`QPFilter`, only the shaft capsule (the paper's instrument)
``qp-haptic``  :class:`QPFilter` with the haptic proxy force on the master
``apf``        :class:`APFController`, repulsive force only (paper, first experiment)
``apf-guided`` :class:`APFController`, repulsive + guiding force (paper, second)
``placo``      :class:`PlacoController`, the same task in placo's solver
=============  =====================================================================

``make_controller(name, robot, fixtures, trocar, **overrides)``: each override is either
a field of that controller's params dataclass (``safety_distance_m=0.002``) or one of its
constructor keywords (``solver="daqp"``, ``distance_backend="coal"``, ``params=...``), or
one of the options every controller has (:data:`BASE_OPTIONS`: ``budget_s``,
``max_consecutive_overruns``, ``joint_limit_tolerance_rad``; see
:mod:`vfix.control.controller`).
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from vfix.control.apf import APFController, APFParams
from vfix.control.controller import Controller, checked_params
from vfix.control.placo_controller import PlacoController, PlacoParams
from vfix.control.qp_filter import QPFilter
from vfix.control.qp_params import QPFilterParams
from vfix.errors import InvalidInputError, UnknownBackendError
from vfix.fixtures import FixtureSet
from vfix.robot import SHAFT_CAPSULE_NAME, RobotModel


@dataclass(frozen=True)
class _Entry:
    cls: type[Controller]
    params: Callable[[], Any]  # the preset params of this name
    summary: str


_REGISTRY: dict[str, _Entry] = {
    "qp": _Entry(QPFilter, QPFilterParams, "QP filter, whole arm + RCM"),
    "qp-tip": _Entry(
        QPFilter, lambda: QPFilterParams(capsules=(SHAFT_CAPSULE_NAME,)), "QP filter, shaft only"
    ),
    "qp-haptic": _Entry(
        QPFilter, lambda: QPFilterParams(haptic=True), "QP filter + haptic proxy force"
    ),
    "apf": _Entry(APFController, lambda: APFParams(mode="repulsive"), "APF, repulsive only"),
    "apf-guided": _Entry(
        APFController, lambda: APFParams(mode="repulsive+guiding"), "APF, repulsive + guiding"
    ),
    "placo": _Entry(PlacoController, PlacoParams, "placo KinematicsSolver, same task"),
}

CONTROLLER_NAMES: tuple[str, ...] = tuple(sorted(_REGISTRY))
"""Every name :func:`make_controller` accepts."""

#: Options of the :class:`Controller` base class, accepted for every name.
BASE_OPTIONS: tuple[str, ...] = (
    "budget_s",
    "joint_limit_tolerance_rad",
    "max_consecutive_overruns",
)


def controller_summary(name: str) -> str:
    """One line saying what the controller ``name`` is."""
    return _entry(name).summary


def controller_class(name: str) -> type[Controller]:
    """The class :func:`make_controller` builds for ``name``.

    Raises:
        UnknownBackendError: Not a name of :data:`CONTROLLER_NAMES`.
    """
    return _entry(name).cls


def params_fields(name: str) -> tuple[str, ...]:
    """The fields of ``name``'s params dataclass (the options it takes besides keywords).

    Raises:
        UnknownBackendError: Not a name of :data:`CONTROLLER_NAMES`.
    """
    return tuple(f.name for f in dataclasses.fields(_entry(name).params()))


def make_controller(
    name: str,
    robot: RobotModel,
    fixtures: FixtureSet,
    trocar_in_base: np.ndarray,
    **overrides: Any,
) -> Controller:
    """Build the controller registered as ``name``.

    Args:
        name: One of :data:`CONTROLLER_NAMES`.
        robot: Kinematic model.
        fixtures: Live fixture set.
        trocar_in_base: Trocar point in the base frame [m], (3,).
        **overrides: Params fields of the preset, constructor keywords, or
            :data:`BASE_OPTIONS`.

    Raises:
        UnknownBackendError: ``name`` is not registered (the message lists the names).
        InvalidInputError: An override is neither a params field nor a keyword, or a
            value is invalid (raised by the params' validation).
    """
    entry = _entry(name)
    base = {k: overrides.pop(k) for k in BASE_OPTIONS if k in overrides}
    params, kwargs = _params_and_keywords(name, entry, overrides)
    controller = entry.cls(robot, fixtures, trocar_in_base, params=params, **kwargs)
    controller.name = name
    if "joint_limit_tolerance_rad" in base:
        controller.set_joint_limit_tolerance(base["joint_limit_tolerance_rad"])
    if "budget_s" in base or "max_consecutive_overruns" in base:
        controller.set_budget(base.get("budget_s"), base.get("max_consecutive_overruns", 3))
    return controller


def check_overrides(name: str, overrides: dict[str, Any]) -> None:
    """Raise unless ``make_controller(name, ..., **overrides)`` accepts these options'
    names and params values (keyword and base-option values are checked when it builds).

    Raises:
        UnknownBackendError: ``name`` is not registered.
        InvalidInputError: An unknown option, or a params value its validation rejects.
    """
    overrides = {k: v for k, v in overrides.items() if k not in BASE_OPTIONS}
    _params_and_keywords(name, _entry(name), overrides)


def _params_and_keywords(
    name: str, entry: _Entry, overrides: dict[str, Any]
) -> tuple[Any, dict[str, Any]]:
    """The preset params with the overrides applied (validated), and the keywords."""
    keywords = {
        k for k, v in inspect.signature(entry.cls.__init__).parameters.items()
        if v.kind is inspect.Parameter.KEYWORD_ONLY
    }  # fmt: skip
    overrides = dict(overrides)
    params = overrides.pop("params", None)
    params = (
        entry.params() if params is None else checked_params(params, entry.cls.params_type, name)
    )
    fields = {f.name for f in dataclasses.fields(params)}
    unknown = sorted(set(overrides) - fields - keywords)
    if unknown:
        raise InvalidInputError(
            f"controller {name!r} has no option {unknown}; params fields: {sorted(fields)}, "
            f"keywords: {sorted(keywords - {'params'})}, options: {list(BASE_OPTIONS)}"
        )
    changes = {k: v for k, v in overrides.items() if k in fields}
    if changes:
        params = dataclasses.replace(params, **changes)
    return params, {k: v for k, v in overrides.items() if k not in fields}


def _entry(name: str) -> _Entry:
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise UnknownBackendError(
            f"unknown controller {name!r}; choose one of {list(CONTROLLER_NAMES)}"
        ) from None
