"""The 3-D scene on the page: MuJoCo's geoms, the fixtures, the tip, the force arrow.

Shared by the live page and the replay. Geoms are added once as meshes in their own frame
and moved to MuJoCo's poses; fixtures are drawn from the fixture set (translucent; red
while the arm is within the controller's threshold of them); each fixture's scene node is
``/fixtures/<name>``, so the page's scene tree lists every fixture.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

from vfix.errors import BackendNotInstalledError
from vfix.fixtures import Fixture
from vfix.viewer.geom_meshes import geom_quaternions, scene_meshes

#: Colours (0-255) of an idle and an active fixture, and their opacity.
FIXTURE_RGB, ACTIVE_RGB, FIXTURE_OPACITY = (90, 160, 255), (235, 60, 50), 0.35
#: Length of the force arrow per newton [m/N].
ARROW_M_PER_N = 0.02
#: Pose changes below this are not sent [m, and quaternion components]: the page renders
#: on demand, and an arm at rest should not cost a software-rendered frame 30 times a second.
POSE_TOLERANCE = 1e-5


def import_viser() -> Any:
    """The ``viser`` module, imported on first use (``import vfix`` stays light).

    Raises:
        BackendNotInstalledError: viser is not installed (says how to install it).
    """
    try:
        import viser
    except ImportError as e:
        raise BackendNotInstalledError(
            "the viewer needs viser: pip install 'vfix[viewer]' (or `make install`)"
        ) from e
    return viser


def _rgb(rgba) -> tuple[int, int, int]:
    return tuple(round(255 * c) for c in rgba[:3])


class SceneView:
    """The scene graph of one :class:`~vfix.sim.Scene` on a viser server.

    Args:
        server: The ``viser.ViserServer``.
        scene: The compiled scene (its geoms are drawn at their current poses).
    """

    def __init__(self, server: Any, scene: Any) -> None:
        self.server, self.scene = server, scene
        server.scene.set_up_direction("+z")
        self._meshes = scene_meshes(scene.model)
        self._ids = np.array([m.geom_id for m in self._meshes], dtype=int)
        self._moving = np.array([m.moves for m in self._meshes], dtype=bool)
        self._handles = []
        for m in self._meshes:
            opacity = None if m.rgba[3] >= 1.0 else m.rgba[3]
            self._handles.append(
                server.scene.add_mesh_simple(
                    f"/scene/{m.name}", m.vertices, m.faces, color=_rgb(m.rgba),
                    opacity=opacity, cast_shadow=False,
                )
            )  # fmt: skip
        self._fixtures: dict[str, tuple[Fixture, Any, bool]] = {}
        self._tip = server.scene.add_icosphere("/tip", radius=0.004, color=(255, 200, 0))
        self._last_force: np.ndarray | None = None
        self._last_tip = np.full(3, np.inf)
        self._sent = np.zeros((len(self._meshes), 7))  # the poses the page has
        self.set_geom_poses(scene.data.geom_xpos, scene.data.geom_xmat, moving_only=False)
        t = scene.trocar_in_base
        # Beside the arm, looking at the work site below the trocar (shadows cost too much
        # in a software-rendered browser: none are cast).
        server.initial_camera.position = tuple(t + np.array([0.4, -0.62, 0.2]))
        server.initial_camera.look_at = tuple(t + np.array([0.0, 0.0, -0.12]))

    @property
    def geom_names(self) -> tuple[str, ...]:
        """Names of the geoms drawn (scene nodes ``/scene/<name>``)."""
        return tuple(m.name for m in self._meshes)

    def set_geom_poses(
        self, geom_xpos: np.ndarray, geom_xmat: np.ndarray, *, moving_only: bool = True
    ) -> None:
        """Move the drawn geoms to MuJoCo's poses (G, 3) [m] and (G, 9)."""
        pick = np.flatnonzero(self._moving) if moving_only else np.arange(len(self._meshes))
        ids = self._ids[pick]
        pos, quats = geom_xpos[ids], geom_quaternions(geom_xmat[ids])
        if moving_only:
            change = np.maximum(
                np.abs(pos - self._sent[pick, :3]).max(axis=1),
                np.abs(quats - self._sent[pick, 3:]).max(axis=1),
            )
            keep = change > POSE_TOLERANCE
            pick, pos, quats = pick[keep], pos[keep], quats[keep]
        for i, p, quat in zip(pick, pos, quats, strict=True):
            h = self._handles[i]
            h.position, h.wxyz = p, quat
            self._sent[i, :3], self._sent[i, 3:] = p, quat

    def set_tip(self, p_tip_m: np.ndarray) -> None:
        """The tip marker at ``p_tip_m`` [m]."""
        if np.abs(p_tip_m - self._last_tip).max() > POSE_TOLERANCE:
            self._tip.position = self._last_tip = np.array(p_tip_m, dtype=float)

    def set_force(self, p_tip_m: np.ndarray, force_n: np.ndarray) -> None:
        """The master force [N] as an arrow from the tip (hidden below 1 mN)."""
        f = np.asarray(force_n, float)
        if self._last_force is not None and np.allclose(f, self._last_force, atol=1e-3):
            return
        self._last_force = f
        end = p_tip_m + ARROW_M_PER_N * f
        self.server.scene.add_arrows(
            "/force", np.array([[p_tip_m, end]]), (255, 40, 200), shaft_radius=0.0015,
            head_radius=0.004, head_length=0.008, visible=bool(np.linalg.norm(f) > 1e-3),
        )  # fmt: skip

    def set_fixtures(
        self, fixtures: Iterable[Fixture], active: Iterable[str] = (), poses=None
    ) -> None:
        """Draw exactly ``fixtures`` (added, replaced and removed ones updated), those in
        ``active`` highlighted; ``poses`` maps a moving fixture's name to its
        :class:`~vfix.fixtures.FixtureMotion` (rest-frame vertices placed by it).
        """
        wanted = {f.name: f for f in fixtures}
        active, poses = set(active), poses or {}
        for name in [n for n, (f, _, _) in self._fixtures.items() if wanted.get(n) is not f]:
            self._fixtures.pop(name)[1].remove()
        for name, f in wanted.items():
            if name not in self._fixtures:
                h = self.server.scene.add_mesh_simple(
                    f"/fixtures/{name}", f.vertices, f.triangles, color=FIXTURE_RGB,
                    opacity=FIXTURE_OPACITY, side="double", cast_shadow=False,
                )  # fmt: skip
                self._fixtures[name] = (f, h, False)
            f, h, was_active = self._fixtures[name]
            if (name in active) != was_active:
                h.color = ACTIVE_RGB if name in active else FIXTURE_RGB
                self._fixtures[name] = (f, h, name in active)
            if name in poses:
                motion = poses[name]
                h.position = motion.translation_m
                h.wxyz = geom_quaternions(np.asarray(motion.rotation).reshape(1, 9))[0]

    @property
    def fixture_names(self) -> tuple[str, ...]:
        """Names of the fixtures drawn (scene nodes ``/fixtures/<name>``)."""
        return tuple(self._fixtures)
