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
constructor keywords (``solver="daqp"``, ``distance_backend="coal"``, ``params=...``).
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from vfix.control.apf import APFController, APFParams
from vfix.control.controller import Controller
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


def controller_summary(name: str) -> str:
    """One line saying what the controller ``name`` is."""
    return _entry(name).summary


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
        **overrides: Params fields of the preset, or constructor keywords.

    Raises:
        UnknownBackendError: ``name`` is not registered (the message lists the names).
        InvalidInputError: An override is neither a params field nor a keyword, or a
            value is invalid (raised by the params' validation).
    """
    entry = _entry(name)
    keywords = {
        k for k, v in inspect.signature(entry.cls.__init__).parameters.items()
        if v.kind is inspect.Parameter.KEYWORD_ONLY
    }  # fmt: skip
    params = overrides.pop("params", None) or entry.params()
    fields = {f.name for f in dataclasses.fields(params)}
    unknown = sorted(set(overrides) - fields - keywords)
    if unknown:
        raise InvalidInputError(
            f"controller {name!r} has no option {unknown}; params fields: {sorted(fields)}, "
            f"keywords: {sorted(keywords - {'params'})}"
        )
    changes = {k: v for k, v in overrides.items() if k in fields}
    kwargs = {k: v for k, v in overrides.items() if k not in fields}
    if changes:
        params = dataclasses.replace(params, **changes)
    controller = entry.cls(robot, fixtures, trocar_in_base, params=params, **kwargs)
    controller.name = name
    return controller


def _entry(name: str) -> _Entry:
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise UnknownBackendError(
            f"unknown controller {name!r}; choose one of {list(CONTROLLER_NAMES)}"
        ) from None
