"""Motion-constraint controllers: the paper's APF forces, the QP filter, a placo peer."""

from vfix.control.apf import APFController, APFParams
from vfix.control.apf_forces import (
    APFForces,
    apf_forces,
    guiding_force,
    lever_ratio,
    repulsive_force,
    repulsive_potential,
)
from vfix.control.controller import ControlDiagnostics, Controller, ControlOutput, ControlStatus
from vfix.control.placo_controller import PlacoController, PlacoParams
from vfix.control.qp_filter import QPFilter
from vfix.control.qp_params import QPFilterParams
from vfix.control.rcm_tracking import (
    RCMTracker,
    RCMTrackingParams,
    RCMTrackingResult,
    rcm_tracking_qdot,
)
from vfix.control.registry import CONTROLLER_NAMES, controller_summary, make_controller
from vfix.control.watchdog import CommandWatchdog

__all__ = [
    "CONTROLLER_NAMES",
    "APFController",
    "APFForces",
    "APFParams",
    "CommandWatchdog",
    "ControlDiagnostics",
    "ControlOutput",
    "ControlStatus",
    "Controller",
    "PlacoController",
    "PlacoParams",
    "QPFilter",
    "QPFilterParams",
    "RCMTracker",
    "RCMTrackingParams",
    "RCMTrackingResult",
    "apf_forces",
    "controller_summary",
    "guiding_force",
    "lever_ratio",
    "make_controller",
    "rcm_tracking_qdot",
    "repulsive_force",
    "repulsive_potential",
]
