"""The loader's speed bound on moving organs of odd shapes: a thin non-convex mesh (its
smallest width is its thinnest wall, not its hull's width) and a trajectory rotating a
half turn between two samples (slerped about its own axis, no jump at the sample)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from vfix.errors import ScenarioError
from vfix.geometry.convex_hull import ConvexHull
from vfix.geometry.triangle_mesh import TriangleMesh
from vfix.scenarios import load_scenario
from vfix.scenarios.motion_speed import peak_speed, smallest_width
from vfix.scenarios.organ_motion import OrganMotionDef

WALL_MM = 1.0


def _l_wall(wall_mm: float = WALL_MM) -> tuple[np.ndarray, np.ndarray]:
    """An L-shaped plate, 60 mm arms and height, walls ``wall_mm`` thick (mm units)."""
    w = wall_mm
    prof = [(0, 0), (60, 0), (60, w), (w, w), (w, 60), (0, 60)]
    n = len(prof)
    v = [(x, y, 0.0) for x, y in prof] + [(x, y, 60.0) for x, y in prof]
    f = []
    for a, b, c, d in [(0, 1, 2, 3), (0, 3, 4, 5)]:
        f += [(a, b, c), (a, c, d), (a + n, c + n, b + n), (a + n, d + n, c + n)]
    for i in range(n):
        j = (i + 1) % n
        f += [(i, j + n, j), (i, i + n, j + n)]
    return np.array(v, float), np.array(f)


def _hull_width(vertices: np.ndarray) -> float:
    h = ConvexHull.from_points(vertices)
    return float(np.min(h.offsets - np.min(h.normals @ h.vertices.T, axis=1)))


@pytest.mark.parametrize("wall_mm", [1.0, 0.3, 5.0])
def test_a_thin_mesh_wall_is_its_smallest_width_not_its_hull(wall_mm):
    v, f = _l_wall(wall_mm)
    mesh = TriangleMesh(v * 1e-3, f)
    width = smallest_width(mesh)
    assert width <= wall_mm * 1e-3 * (1 + 1e-9), (width, _hull_width(mesh.vertices))
    assert width >= wall_mm * 1e-3 * (1 - 1e-9)


def test_a_thin_mesh_moving_past_the_shaft_in_one_cycle_is_refused(tmp_path):
    """The fuzzer's scene: 10 mm per 5 ms cycle of a 1 mm wall (the hull width, 43 mm,
    let it through, and the judge saw no collision as it passed the shaft)."""
    v, f = _l_wall()
    (tmp_path / "wall.obj").write_text(
        "".join(f"v {x} {y} {z}\n" for x, y, z in v)
        + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in f)
    )
    (tmp_path / "wall.toml").write_text(
        """name = "wall_pass"
duration_s = 0.3
dt_s = 0.005
[controller]
threshold_m = 0.02
[[organs]]
name = "wall"
shape = "mesh"
mesh_file = "wall.obj"
scale = 0.001
center_m = [0.42, -0.1055, 0.15]
[organs.motion]
kind = "trajectory"
samples = [[0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], [0.1, 0.0, 0.2, 0.0, 1.0, 0.0, 0.0, 0.0]]
[operator]
[[operator.goals]]
position_m = [0.45, 0.0, 0.12]
t_s = 0.1
[sim]
marking_phase = false
"""
    )
    with pytest.raises(ScenarioError, match=r"'wall'.*smallest width \(1 mm\)"):
        load_scenario(tmp_path / "wall.toml")


def test_a_convex_mesh_keeps_its_hull_width():
    """Guard (passes before the fix too): on convex meshes the wall measure does not
    undercut the exact width (a box), nor a sphere's diameter by more than its facets."""
    import trimesh

    box = trimesh.creation.box(extents=(0.02, 0.05, 0.08))
    assert smallest_width(TriangleMesh(np.asarray(box.vertices), np.asarray(box.faces))) == (
        pytest.approx(0.02, rel=1e-12)
    )
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    width = smallest_width(TriangleMesh(np.asarray(ball.vertices), np.asarray(ball.faces)))
    assert 0.99 * 0.06 <= width <= 0.06


# --- a trajectory's half turn --------------------------------------------------------


def _pair(angle: float, axis: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Two samples 1 s apart: ``start`` (w, x, y, z), then ``angle`` about ``axis`` more."""
    ra = Rotation.from_quat(start[[1, 2, 3, 0]])
    rb = Rotation.from_rotvec(angle * axis) * ra
    qb = rb.as_quat()[[3, 0, 1, 2]]
    qb = qb if qb @ start >= 0 else -qb
    return np.array([[0.0, 0, 0, 0, *start], [1.0, 0, 0, 0, *qb]])


@pytest.mark.parametrize(
    "angle",
    [1e-9, 1e-6, 0.3, 2.0, math.pi - 1e-3, math.pi - 1e-6, math.pi - 1e-9,
     math.pi - 1e-12, math.pi - 1e-15, math.pi],
)  # fmt: skip
def test_a_trajectory_slerps_like_scipy_up_to_a_half_turn(angle):
    rng = np.random.default_rng(7)
    for _ in range(5):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        start = rng.normal(size=4)
        start /= np.linalg.norm(start)
        samples = _pair(angle, axis, start)
        motion = OrganMotionDef("trajectory", samples=samples)
        rot = Rotation.from_quat(samples[:, [5, 6, 7, 4]])
        slerp = Slerp([0.0, 1.0], rot)
        for u in (0.25, 0.5, 0.75, 1 - 1e-9):
            want = slerp([u]).as_matrix()[0]
            got = motion.motion_at(u).rotation
            assert np.abs(got - want).max() < 1e-9, (angle, u, np.abs(got - want).max())


def test_a_half_turn_moves_no_faster_than_the_loaders_bound():
    """The organ's sampled speed (its surface points, one control cycle apart) stays
    under peak_speed's bound; before the fix it snapped 200 mm in the last cycle."""
    from vfix.geometry.shapes import Sphere

    ball = Sphere(radius=0.03, center_in_base=np.array([0.1, 0.0, 0.0]))
    samples = np.array([[0.0, 0, 0, 0, 1, 0, 0, 0], [1.0, 0, 0, 0, 0, 0, 1, 0],
                        [2.0, 0, 0, 0, 0, 0, 1, 0]])  # fmt: skip
    motion = OrganMotionDef("trajectory", samples=samples)
    bound, _ = peak_speed(motion, ball)
    points = ball.sample_surface(200, np.random.default_rng(0))
    dt = 1e-3
    last = None
    fastest = 0.0
    for t in np.arange(0.0, 2.0 + dt / 2, dt):
        m = motion.motion_at(float(t))
        now = points @ m.rotation.T + m.translation_m
        if last is not None:
            fastest = max(fastest, float(np.linalg.norm(now - last, axis=1).max()) / dt)
        last = now
    assert fastest <= bound * (1 + 1e-9), (fastest, bound)
    centre = motion.motion_at(0.5)
    assert np.allclose(centre.rotation @ [0.1, 0, 0] + centre.translation_m, [0, 0, -0.1])


def test_a_thin_shape_of_the_callers_own_is_measured_by_its_wall():
    """The same for a shape known by its signed distance only: an L of two 1 mm plates
    (the hull of its surface samples is ~40 mm wide)."""
    from dataclasses import dataclass

    from vfix.geometry.shapes import Box, Shape

    def plate(half: list[float]) -> Box:
        return Box(half_extents=np.array(half), center_in_base=np.array(half))

    arms = (plate([0.03, 0.0005, 0.03]), plate([0.0005, 0.03, 0.03]))

    @dataclass(frozen=True, eq=False)
    class Ell(Shape):
        @property
        def bounding_radius(self) -> float:
            return 0.11

        def _sd(self, p):
            return np.minimum(arms[0].signed_distance(p), arms[1].signed_distance(p))

        def _sample(self, n, rng):
            pts = np.vstack([a.sample_surface(4 * n, rng) for a in arms])
            return rng.permutation(pts[np.abs(self._sd(pts)) < 1e-12])[:n]

    width = smallest_width(Ell())
    assert 0.9e-3 <= width <= 1e-3 * (1 + 1e-6), width
