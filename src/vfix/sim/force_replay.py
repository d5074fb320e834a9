"""The paper's forces of a finished episode, replayed through the controller's own law.

An APF episode logs only the saturated master force. Its parts (the repulsive and guiding
forces of every fixture, before the mapping :math:`k = |PQ| / |P_1Q|` and the
saturation) are what the paper's figures show, so :func:`replay_apf_forces` rebuilds the
episode's controller, with the fixtures it had at each cycle (a fixture added mid-run
only from its event on), and evaluates
:meth:`~vfix.control.APFController.forces` at every logged joint configuration and
commanded velocity. The replay is exact: its master force equals the logged one
(``master_n``; the experiments report the largest difference as ``replay_error_n``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vfix.control import APFController, make_controller
from vfix.control.registry import controller_class
from vfix.errors import InvalidInputError
from vfix.fixtures import FixtureSet
from vfix.robot import RobotModel
from vfix.sim.episode_scene import controller_options
from vfix.sim.results import EpisodeResult


@dataclass(frozen=True)
class ForceReplay:
    """Per-cycle forces of an APF episode [N], (N, 3) each, and the instrument's distance.

    Attributes:
        repulsive_n: Sum over the fixtures in range of :math:`F_r / k` (at the fulcrum side).
        guiding_n: The same for the guiding force :math:`F_g / k`.
        at_tip_n: Sum of the forces at the tip (after the mapping), before saturation.
        master_n: The master force the controller rendered (saturated).
        instrument_distance_m: (N,) the instrument's smallest fixture distance [m].
        max_force_n: The saturation [N].
    """

    repulsive_n: np.ndarray
    guiding_n: np.ndarray
    at_tip_n: np.ndarray
    master_n: np.ndarray
    instrument_distance_m: np.ndarray
    max_force_n: float


def replay_apf_forces(result: EpisodeResult) -> ForceReplay:
    """Replay ``result`` through its controller's force law (module docstring).

    Raises:
        InvalidInputError: The episode's controller is not an APF controller.
    """
    s, log, name = result.scenario, result.log, result.controller_name
    if not issubclass(controller_class(name), APFController):
        raise InvalidInputError(
            f"{name!r} is not an APF controller: only the APF has forces to replay"
        )
    added = {fixture for _, fixture in result.fixture_events}
    live = FixtureSet(f for f in result.fixtures if f.name not in added)
    by_name = {f.name: f for f in result.fixtures}
    pending = sorted(result.fixture_events)
    robot = RobotModel(s.robot)
    controller = make_controller(name, robot, live, s.trocar_in_base, **controller_options(s, name))
    n = log.t.size
    rep, gui, tip, master = (np.zeros((n, 3)) for _ in range(4))
    instrument = np.zeros(n)
    for k in range(n):
        while pending and pending[0][0] <= log.t[k]:
            live.add(by_name[pending.pop(0)[1]])
        robot.update(log.q[k])
        master[k], used, instrument[k] = controller.forces(log.v_des[k])
        for f in used:
            rep[k] += f.repulsive / f.k
            gui[k] += f.guiding / f.k
            tip[k] += f.at_tip
    return ForceReplay(rep, gui, tip, master, instrument, float(controller.params.max_force_n))
