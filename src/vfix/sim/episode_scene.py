"""How an episode's scene is built from its scenario: every fixture built and
pre-allocated (a group: its convex pieces), the moving organs' fixtures attached to them,
and the options each controller gets from the scene.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from vfix.control.registry import params_fields
from vfix.fixtures import Fixture
from vfix.fixtures.fixture_group import FixtureGroup
from vfix.robot import RobotModel
from vfix.sim.fixture_build import BuiltFixture, build_fixture, fixture_seed
from vfix.sim.scene import Scene, SceneConfig

if TYPE_CHECKING:
    from vfix.scenarios.schema import Scenario

#: Fields the scene's d_th is written to, in the first one a controller's params have.
THRESHOLD_FIELDS = ("threshold_m", "activation_distance_m")


def controller_options(scenario: Scenario, controller_name: str) -> dict:
    """The options the scenario gives ``controller_name``: its overrides, plus the scene's
    :math:`d_{th}` (``threshold_m``) in the field of :data:`THRESHOLD_FIELDS` the
    controller's params have, unless an override sets it.

    Raises:
        UnknownBackendError: Unknown controller name.
    """
    options = scenario.overrides_for(controller_name)
    fields = params_fields(controller_name)
    key = next((k for k in THRESHOLD_FIELDS if k in fields), None)
    if key is not None and key not in options:  # an explicit override wins
        options[key] = scenario.threshold_m
    return options


def attached_fixtures(scenario: Scenario) -> dict[str, str]:
    """Fixture name -> organ name, for the fixtures of organs that move (marked at rest,
    so their rest frame is the base frame and they move as the organ does).
    """
    moving = {o.name for o in scenario.organs if o.motion is not None}
    return {f.name: f.organ for f in scenario.fixtures if f.organ in moving}


def fixture_pieces(fixture: Fixture | FixtureGroup) -> tuple[Fixture, ...]:
    """The convex fixtures of a built fixture: itself, or a group's pieces."""
    return fixture.pieces if isinstance(fixture, FixtureGroup) else (fixture,)


def scene_config(scenario: Scenario, fixtures: tuple[Fixture | FixtureGroup, ...]) -> SceneConfig:
    """The scene of ``scenario`` with ``fixtures`` (a group: its pieces) pre-allocated
    (hidden until shown).
    """
    attached = attached_fixtures(scenario)
    return SceneConfig(
        organs=scenario.organs,
        trocar_in_base=scenario.trocar_in_base,
        fixtures=tuple(p for f in fixtures for p in fixture_pieces(f)),
        fixture_organs=tuple(
            (p.name, attached[f.name])
            for f in fixtures
            if f.name in attached
            for p in fixture_pieces(f)
        ),
        sim=scenario.sim,
        timestep_s=scenario.dt_s,
    )


def build_scene(
    scenario: Scenario, robot: RobotModel, seed: int
) -> tuple[Scene, dict[str, BuiltFixture]]:
    """Build every fixture of ``scenario`` and the scene that holds them all.

    Returns:
        The compiled scene (arm at rest at ``home_q``) and fixture name -> the built
        fixture (every fixture, hidden until shown; its marks in visiting order).
    """
    built = {
        f.name: build_fixture(scenario, robot, f, fixture_seed(seed, i))
        for i, f in enumerate(scenario.fixtures)
    }
    config = scene_config(scenario, tuple(b.fixture for b in built.values()))
    scene = Scene(scenario.robot, config)
    scene.set_q(scenario.home_q)
    return scene, built
