"""Results of the episode's pure set-up steps, kept per process by the bytes of their inputs.

Building a marked fixture (an IK solve per mark) and planning the marking phase's legs
(IK and contact tests along every transit) are pure functions of the scenario and the
robot, and take 0.1-2 s of an episode whose task loop takes ~1 s. A campaign runs each
scene with several controllers, and the stress generator builds a scene's fixtures
before its episodes do: :class:`InputCache` keeps the last results by the pickled bytes
of their inputs. Equal bytes mean equal inputs; inputs that pickle differently (or not at
all) only miss. Errors are not kept.
"""

from __future__ import annotations

import pickle
from collections import OrderedDict
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from vfix.robot import RobotModel

T = TypeVar("T")


def robot_inputs(robot: RobotModel) -> tuple:
    """What a kinematic model's answers depend on: its description and its URDF's stamp."""
    urdf = Path(robot.description.urdf_path).stat()
    return robot.description, urdf.st_mtime_ns, urdf.st_size


class InputCache:
    """The last ``keep`` results of a pure function, by the bytes of its inputs.

    Args:
        keep: How many results to keep (least recently used dropped first), >= 1.
    """

    def __init__(self, keep: int) -> None:
        self.keep = keep
        self._kept: OrderedDict[bytes, object] = OrderedDict()

    def get_or_build(self, inputs: tuple, build: Callable[[], T]) -> tuple[T, bool]:
        """``(build(), False)``, or ``(the kept result, True)`` for inputs seen before.

        ``build`` must be a pure function of ``inputs``; its result is shared by every
        later hit, so nobody may change it.
        """
        try:
            key = pickle.dumps(inputs, protocol=pickle.HIGHEST_PROTOCOL)
        except (pickle.PicklingError, TypeError, AttributeError):  # a user's own class
            return build(), False
        if key in self._kept:
            self._kept.move_to_end(key)
            return self._kept[key], True
        value = build()
        self._kept[key] = value
        while len(self._kept) > self.keep:
            self._kept.popitem(last=False)
        return value, False

    def __len__(self) -> int:
        return len(self._kept)

    def clear(self) -> None:
        """Forget everything kept."""
        self._kept.clear()
