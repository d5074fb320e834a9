"""A start inside the controller's own safety distance of a fixture is refused (between
two such fixtures the arm held still all run), an episode counts a fallback's messages
together however its numbers change, and a hull flattened by the merge names
``merge_radius_m``.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from vfix.errors import DegenerateHullError, InvalidStartError
from vfix.fixtures import Fixture
from vfix.scenarios import loads_scenario
from vfix.sim import STATUS_NAMES, run_episode
from vfix.sim.episode import EpisodeRunner
from vfix.stress.summary import episode_record

#: The home shaft (radius 4 mm) at x = 0.45, y = 0, in a 9.2 mm slot between two
#: fixtures: 0.6 mm from each, inside the default 1 mm safety distance, not touching.
SQUEEZE = """name = "squeeze"
seed = 11
duration_s = 0.05
[controller]
threshold_m = 0.02
{overrides}
[[organs]]
name = "left"
shape = "box"
half_extents_m = [0.03, 0.002, 0.03]
center_m = [0.45, -0.0085, 0.12]
protected = false
[[organs]]
name = "right"
shape = "box"
half_extents_m = [0.03, 0.002, 0.03]
center_m = [0.45, 0.0085, 0.12]
protected = false
[[fixtures]]
name = "vl"
source = "points"
organ = "left"
inflation = 1.0
merge_radius_m = 0.001
points_m = [[0.42,-0.0105,0.09],[0.48,-0.0105,0.09],[0.42,-0.0046,0.09],[0.48,-0.0046,0.09],
            [0.42,-0.0105,0.15],[0.48,-0.0105,0.15],[0.42,-0.0046,0.15],[0.48,-0.0046,0.15]]
[[fixtures]]
name = "vr"
source = "points"
organ = "right"
inflation = 1.0
merge_radius_m = 0.001
points_m = [[0.42,0.0105,0.09],[0.48,0.0105,0.09],[0.42,0.0046,0.09],[0.48,0.0046,0.09],
            [0.42,0.0105,0.15],[0.48,0.0105,0.15],[0.42,0.0046,0.15],[0.48,0.0046,0.15]]
[operator]
[[operator.goals]]
position_m = [0.45, 0.0, 0.06]
t_s = 0.02
"""

#: A fixture added at t = 0.3 s around the shaft: the QP recovers for hundreds of cycles,
#: each message with that cycle's distance.
ADDED_ON_TIP = """name = "fx_added_on_tip"
seed = 1
duration_s = 1.0
[controller]
threshold_m = 0.02
[[organs]]
name = "organ"
shape = "box"
half_extents_m = [0.03, 0.03, 0.02]
center_m = [0.46, 0.05, 0.04]
[operator]
[[operator.goals]]
position_m = [0.45, 0.0, 0.10]
t_s = 0.5
[[fixtures_added]]
name = "box_at_tip"
source = "points"
t_s = 0.3
points_m = [[0.43,-0.02,0.08],[0.47,-0.02,0.08],[0.43,0.02,0.08],[0.47,0.02,0.08],
            [0.43,-0.02,0.12],[0.47,-0.02,0.12],[0.43,0.02,0.12],[0.47,0.02,0.12]]
"""


@pytest.mark.parametrize("controller", ["qp", "qp-tip"])
def test_start_inside_the_safety_distance_is_refused(controller):
    with pytest.raises(InvalidStartError) as e:
        run_episode(loads_scenario(SQUEEZE.format(overrides="")), controller)
    text = str(e.value)
    for part in ("shaft", "'vl'", "0.60 mm", "1.00 mm", "safety_distance_m", "home_q"):
        assert part in text, (part, text)
    assert f"[controller.{controller}]" in text


def test_the_check_uses_the_controllers_own_safety_distance():
    # Below 0.6 mm the start is outside it; APF has no safety distance at all.
    lower = SQUEEZE.format(overrides="[controller.qp]\nsafety_distance_m = 0.0005")
    with pytest.raises(InvalidStartError):
        run_episode(loads_scenario(SQUEEZE.format(overrides="")), "qp")
    assert run_episode(loads_scenario(lower), "qp").log.t.size == 50
    assert run_episode(loads_scenario(SQUEEZE.format(overrides="")), "apf").log.t.size == 50


def test_a_fallbacks_messages_count_together():
    r = run_episode(loads_scenario(ADDED_ON_TIP), "qp")
    recovering = int(np.count_nonzero(np.array(STATUS_NAMES)[r.log.status] == "recovering"))
    assert recovering > 100
    # One key, the first full text (a readable example, its distance included).
    assert len(r.messages) == 1, list(r.messages)[:5]
    ((text, n),) = r.messages.items()
    assert n == recovering
    assert "'box_at_tip'" in text and " mm " in text and "#" not in text
    # The stress record blanks the numbers with the same function: the same count.
    record = episode_record(r, r.scenario, {})
    assert sum(record["fallback_messages"].values()) == n
    assert len(record["fallback_messages"]) == 1


def test_a_cleared_count_takes_the_next_text_as_its_example():
    runner = EpisodeRunner(loads_scenario(SQUEEZE.format(overrides="")), "apf", 0)
    runner.count_message("shaft 0.60 mm from fixture 'vl': moving it out")
    runner.count_message("shaft 0.70 mm from fixture 'vl': moving it out")
    assert runner.messages == {"shaft 0.60 mm from fixture 'vl': moving it out": 2}
    runner.messages.clear()  # a live session's reset
    runner.count_message("shaft 0.80 mm from fixture 'vl': moving it out")
    assert runner.messages == {"shaft 0.80 mm from fixture 'vl': moving it out": 1}


def test_a_hull_flattened_by_the_merge_names_merge_radius():
    # A 4 mm thick plate: the default 8 mm radius merges its faces into one plane.
    plate = np.array(list(itertools.product([0.42, 0.48], [0.0, 0.004], [0.09, 0.15])))
    with pytest.raises(DegenerateHullError) as e:
        Fixture.from_points(plate, merge_radius=0.008, name="plate")
    text = str(e.value)
    assert "merge_radius_m" in text and "8 marked points merged into 4" in text, text
    assert len(Fixture.from_points(plate, merge_radius=0.001, name="plate").key_points) == 8
    # Four coplanar marks, nothing merged: only the marks can be the cause.
    with pytest.raises(DegenerateHullError) as e:
        Fixture.from_points(plate[::2], merge_radius=0.001, name="flat")
    assert "merge_radius" not in str(e.value)
