"""Fixtures from their definitions: listed points, an organ's sampled surface, a
decomposed mesh, or simulated marking.

A marked fixture comes from :func:`~vfix.fixtures.marking.simulate_marking`: the surgeon
touches points around key positions of the organ and the robot records the forward
kinematics; the marks' configurations come with it, for the marking phase to drive the
arm through (:mod:`vfix.sim.marking_phase`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from vfix._log import logger
from vfix.errors import DegenerateHullError, MarkingError, ScenarioError
from vfix.fixtures import CoverageReport, Fixture, coverage
from vfix.fixtures.fixture_group import FixtureGroup, split_marks
from vfix.fixtures.marking import simulate_marking
from vfix.fixtures.protection import protection_report
from vfix.robot import RobotModel
from vfix.sim.input_cache import InputCache, robot_inputs

if TYPE_CHECKING:
    from vfix.scenarios.schema import FixtureDef, Scenario


def fixture_seed(seed: int, index: int) -> int:
    """An independent seed for the ``index``-th fixture of an episode seeded ``seed``."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


@dataclass(frozen=True)
class BuiltFixture:
    """A fixture of a scenario, built.

    Attributes:
        fixture: The fixture, or the group of convex pieces (source ``"mesh"``, or marks
            split by ``split_radius_m``).
        mark_qs: (N, nq) the mark configurations in visiting order (key position after
            key position) [rad], or None when it was not marked.
        skipped: What marking skipped (:meth:`MarkedPoints.skipped_summary`), or "".
    """

    fixture: Fixture | FixtureGroup
    mark_qs: np.ndarray | None
    skipped: str = ""


def build_fixture(
    scenario: Scenario, robot: RobotModel, fdef: FixtureDef, seed: int
) -> BuiltFixture:
    """The fixture of ``fdef``, with its marks and what marking skipped when marked.

    The fixtures built in this process are kept in :data:`BUILT_FIXTURES` by their inputs
    (:mod:`vfix.sim.input_cache`): all of the scenario this reads but its name, which
    only errors quote.

    Raises:
        ScenarioError: The points do not span a hull.
        MarkingError: A marked fixture kept too few marks for a hull, or covers less than
            ``fdef.min_coverage`` of its organ.
    """
    inputs = (fdef, tuple((o.name, o.shape) for o in scenario.organs),
              scenario.trocar_in_base, scenario.home_q, robot_inputs(robot), seed)  # fmt: skip
    built, kept = BUILT_FIXTURES.get_or_build(
        inputs, lambda: _build_fixture(scenario, robot, fdef, seed)
    )
    if not kept and built.mark_qs is not None:
        built.mark_qs.setflags(write=False)  # shared by every later hit
    if kept and built.skipped:  # as simulate_marking said when it built it
        logger.warning("marking %s: %s", fdef.organ, built.skipped)
    return built


#: The fixtures :func:`build_fixture` keeps per process.
BUILT_FIXTURES = InputCache(keep=256)


def _build_fixture(
    scenario: Scenario, robot: RobotModel, fdef: FixtureDef, seed: int
) -> BuiltFixture:
    qs, marked = None, None
    if fdef.source == "mesh":
        mesh = scenario.organ(fdef.organ).shape
        cache = () if mesh.source_file is None else (Path(mesh.source_file).parent / "cache",)
        group = FixtureGroup.from_mesh(
            mesh, name=fdef.name, inflation=fdef.inflation, margin=fdef.margin_m,
            max_pieces=fdef.max_pieces, threshold=fdef.threshold,
            seed=fdef.decomposition_seed, cache_dirs=cache,
        )  # fmt: skip
        return BuiltFixture(group, None)
    if fdef.source == "points":
        points = fdef.points_m
    else:
        shape = scenario.organ(fdef.organ).shape
        if fdef.source == "surface":
            points = shape.sample_surface(fdef.n_points, np.random.default_rng(seed))
        else:
            marked = simulate_marking(
                robot,
                shape,
                scenario.trocar_in_base,
                n_points=fdef.n_points,
                key_positions=fdef.key_positions_m,
                n_key_positions=fdef.n_key_positions,
                cluster_radius_m=fdef.cluster_radius_m,
                noise_m=fdef.noise_m,
                q_start=scenario.home_q,
                seed=seed,
                obstacles={o.name: o.shape for o in scenario.organs},
            )
            points = marked.points
            offsets = marked.targets[:, None] - marked.key_positions[None]
            owner = np.argmin(np.linalg.norm(offsets, axis=2), axis=1)
            qs = marked.qs[np.argsort(owner, kind="stable")]
    try:
        if fdef.split_radius_m is not None:
            fixture = FixtureGroup.from_marks(
                split_marks(points, max_radius_m=fdef.split_radius_m),
                name=fdef.name, merge_radius=fdef.merge_radius_m,
                inflation=fdef.inflation, margin=fdef.margin_m,
            )  # fmt: skip
        else:
            fixture = Fixture.from_points(
                points,
                merge_radius=fdef.merge_radius_m,
                inflation=fdef.inflation,
                margin=fdef.margin_m,
                name=fdef.name,
            )
    except DegenerateHullError as e:
        if marked is not None and marked.skipped:
            raise MarkingError(
                f"scenario {scenario.name!r}, organ {fdef.organ!r}: "
                f"{marked.skipped_summary()}; the rest span no hull ({e}). {_MARKING_HINT}"
            ) from e
        raise ScenarioError(f"scenario {scenario.name!r}: {e}") from e
    if marked is not None:
        _check_coverage(scenario, fdef, fixture, marked, seed)
    elif fdef.source == "points" and fdef.organ is not None:
        _refuse_far_from_organ(scenario, fdef, fixture, seed)
    return BuiltFixture(fixture, qs, "" if marked is None else marked.skipped_summary())


_MARKING_HINT = (
    "Choose key positions the instrument can reach through the trocar (key_positions_m or "
    "n_key_positions), lower merge_radius_m, or use source = 'surface' for a structure "
    "the instrument cannot reach."
)


#: A points fixture farther than this [m] (and than its organ's size) from the organ it
#: names protects none of it from anywhere the instrument reaches (the arm's reach is
#: under 1 m): its points were typed in other units (mm for m) or for another organ.
FAR_FROM_ORGAN_M = 1.0


def _refuse_far_from_organ(scenario, fdef, fixture, seed: int) -> None:
    """Raise ScenarioError when a points fixture is nowhere near the organ it names
    (:data:`FAR_FROM_ORGAN_M`). Marked fixtures have ``min_coverage`` instead; a points
    fixture beside its organ, moving with it, covering none of it, passes.
    """
    organ = scenario.organ(fdef.organ).shape
    pieces = fixture.pieces if isinstance(fixture, FixtureGroup) else (fixture,)
    surface = organ.sample_surface(1000, np.random.default_rng(seed))
    gap = min(float(p.signed_distance(surface).min()) for p in pieces)
    if gap > max(FAR_FROM_ORGAN_M, organ.bounding_radius):
        raise ScenarioError(
            f"scenario {scenario.name!r}: points fixture {fdef.name!r} is {gap:.3g} m from "
            f"its organ {fdef.organ!r} (more than {FAR_FROM_ORGAN_M:g} m) and protects none "
            "of it; points_m are in metres in the robot base frame: move them onto the "
            "organ, or drop `organ` if the fixture does not belong to it"
        )


def _check_coverage(scenario, fdef, fixture, marked, seed: int) -> None:
    """Raise MarkingError when ``fixture`` covers less than ``fdef.min_coverage`` of its
    organ's surface (:func:`vfix.fixtures.coverage`).
    """
    if fdef.min_coverage <= 0.0:
        return
    organ = scenario.organ(fdef.organ).shape
    if isinstance(fixture, FixtureGroup):
        report = protection_report(fixture, organ, n_surface=1000, n_volume=100, seed=seed)
        report = CoverageReport(report.coverage, 1000, report.worst_outside_m)
    else:
        report = coverage(fixture, organ, n_samples=1000, seed=seed)
    if report.fraction_inside < fdef.min_coverage:
        skipped = marked.skipped_summary() or "every target was recorded"
        raise MarkingError(
            f"scenario {scenario.name!r}: fixture {fdef.name!r} covers "
            f"{report.fraction_inside:.1%} of organ {fdef.organ!r} (min_coverage "
            f"{fdef.min_coverage:.0%}; up to {report.worst_outside_m * 1e3:.1f} mm of it "
            f"outside); {skipped}. {_MARKING_HINT}"
        )
