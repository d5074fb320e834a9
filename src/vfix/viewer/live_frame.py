"""One instant of the live simulation, as the page shows it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LiveFrame:
    """What the page shows of one instant (copies; base frame, SI units).

    Attributes:
        t_s: Simulated time since the last reset [s]; ``cycles`` cycles run in total.
        geom_xpos: (G, 3) geom positions [m]; ``geom_xmat`` (G, 9) their rotations.
        tip_m: Tip position (MuJoCo) [m]; ``goal_m`` the handle's; ``force_n`` the master
            force [N].
        min_distance_m: The controller's smallest capsule-fixture distance [m].
        fixture_distance_m: The MuJoCo judge's arm-to-fixture distance [m] (fixtures of
            the scene file only); ``clearance_m`` arm-to-protected-organ [m].
        rcm_error_m: MuJoCo's lateral shaft-trocar distance [m].
        status: The controller's status; ``message`` the fallback message most cycles
            carried since the previous frame ("" if none); ``fallback_cycles`` the cycles
            with a fallback message since the reset.
        controller: The controller's name; ``paused`` whether the simulation waits.
        realtime_factor: Simulated seconds per wall second over the last second.
        fixture_collisions: Judge collisions with fixtures since the reset;
            ``organ_collisions`` with protected organs.
        fixtures: Names of the live fixture set; ``active`` those within the scenario's
            threshold of the arm (the controller acts on them); ``judged`` those MuJoCo
            judges (in the scene file and unchanged).
        fixture_version: The set's version (changes when a fixture is added/removed).
        marks: Number of points marked for the next fixture.
        error: The last exception of the simulation cycle, or "".
    """

    t_s: float
    cycles: int
    geom_xpos: np.ndarray
    geom_xmat: np.ndarray
    tip_m: np.ndarray
    goal_m: np.ndarray
    force_n: np.ndarray
    min_distance_m: float
    fixture_distance_m: float
    clearance_m: float
    rcm_error_m: float
    status: str
    message: str
    fallback_cycles: int
    controller: str
    paused: bool
    realtime_factor: float
    fixture_collisions: int
    organ_collisions: int
    fixtures: tuple[str, ...]
    active: tuple[str, ...]
    judged: tuple[str, ...]
    fixture_version: int
    marks: int
    error: str
