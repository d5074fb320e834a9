"""Closed loop on the shipped concave organs: with the decomposition the QP filter reaches
the target in the concavity with no judge collision; the paper's single hull blocks it."""

import dataclasses

import pytest

from vfix.scenarios import load_scenario
from vfix.scenarios.schema import FixtureDef
from vfix.sim import compute_metrics, run_episode

SCENES = ("nonconvex_duodenum", "nonconvex_kidney", "nonconvex_stomach")


def single_hull(scenario):
    """The scenario with its organ's fixture replaced by the hull of the organ's vertices
    (the paper's one convex fixture, with the same 2 mm margin).
    """
    f = scenario.fixtures[0]
    mesh = scenario.organ(f.organ).shape
    hull = FixtureDef(f.name, "points", points_m=mesh.to_base(mesh.vertices),
                      merge_radius_m=1e-4, inflation=1.0, margin_m=f.margin_m)  # fmt: skip
    return dataclasses.replace(scenario, fixtures=(hull,))


@pytest.mark.parametrize("name", SCENES)
def test_decomposition_reaches_the_target_and_the_hull_blocks_it(name):
    scenario = load_scenario(name)
    pieces = run_episode(scenario, "qp")
    m = compute_metrics(pieces)
    assert m.goal_reached
    assert pieces.judge.collisions == 0 and pieces.judge.min_distance_m > 0.0
    assert pieces.fixture_judge.min_distance_m > 0.0  # never inside a piece either
    assert len(pieces.fixtures) >= 3  # the group's pieces are the live fixtures
    hull = run_episode(single_hull(scenario), "qp")
    mh = compute_metrics(hull)
    assert not mh.goal_reached
    assert hull.judge.collisions == 0 and hull.fixture_judge.min_distance_m > 0.0
    assert mh.final_tip_error_m > 0.008  # held out of the concavity, not near the target
