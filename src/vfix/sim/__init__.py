"""MuJoCo simulation: scene, simulated surgeon, independent judge, episodes, metrics, plots.

``run_episode(scenario, controller_name, seed=...)`` runs one scenario file with one
controller; :func:`write_metrics`, :func:`plot_episode` and :func:`save_png` turn the
result into ``metrics.json``, plots and renders.
"""

import os

from vfix.errors import SimulationError

try:  # MuJoCo loads the OpenGL backend MUJOCO_GL names when it is first imported
    import mujoco  # noqa: F401
except Exception as e:  # PyOpenGL's AttributeError for osmesa without its library, ...
    raise SimulationError(
        f"importing MuJoCo failed with MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}: {e!r}; "
        "set MUJOCO_GL=egl (what vfix picks when it is unset) or another installed backend"
    ) from e

from vfix.sim.episode import run_episode
from vfix.sim.episode_scene import build_scene
from vfix.sim.fixture_build import build_fixture
from vfix.sim.judge import CapsuleOdometer, JudgeReport, PairJudge
from vfix.sim.marking_phase import run_marking_phase
from vfix.sim.metrics import EpisodeMetrics, compute_metrics, count_oscillations, write_metrics
from vfix.sim.operator import Goal, Operator, OperatorParams
from vfix.sim.plots import plot_distance, plot_episode, plot_force, plot_trajectory
from vfix.sim.render import render_image, save_png
from vfix.sim.results import STATUS_NAMES, EpisodeLog, EpisodeResult, MarkingSummary
from vfix.sim.scene import OrganDef, Scene, SceneConfig
from vfix.sim.scene_spec import build_spec

__all__ = [
    "STATUS_NAMES",
    "CapsuleOdometer",
    "EpisodeLog",
    "EpisodeMetrics",
    "EpisodeResult",
    "Goal",
    "JudgeReport",
    "MarkingSummary",
    "Operator",
    "OperatorParams",
    "OrganDef",
    "PairJudge",
    "Scene",
    "SceneConfig",
    "build_fixture",
    "build_scene",
    "build_spec",
    "compute_metrics",
    "count_oscillations",
    "plot_distance",
    "plot_episode",
    "plot_force",
    "plot_trajectory",
    "render_image",
    "run_episode",
    "run_marking_phase",
    "save_png",
    "write_metrics",
]
