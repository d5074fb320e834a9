"""The randomized adversarial stress campaign (``vfix stress``).

:func:`random_scene` draws a scene and an adversarial operator from one seed;
:func:`run_campaign` runs many of them with several controllers in parallel processes,
resumably, and summarises the safety record per controller (:mod:`vfix.stress.summary`);
:func:`replay` writes one seed's scenario file and runs it the way ``vfix run`` does.
"""

from vfix.stress.adversary import MOVES, adversarial_operator
from vfix.stress.campaign import episode_seed, replay, run_campaign, stress_scenario
from vfix.stress.random_scene import StressScene, random_scene
from vfix.stress.workspace import Workspace, workspace

__all__ = [
    "MOVES",
    "StressScene",
    "Workspace",
    "adversarial_operator",
    "episode_seed",
    "random_scene",
    "replay",
    "run_campaign",
    "stress_scenario",
    "workspace",
]
