r"""How fast a moving organ's points go, and the check that the judge cannot miss a pass.

The judge (and the controller) see an organ at control-cycle instants only. The bounds
on a motion's amplitude and frequency, each on its own, allow an organ that moves more
than its own width in one cycle (1 m at 50 Hz: ~200 m/s), which can pass through the
instrument's shaft between two instants unseen. So the loader bounds the peak speed
:math:`v` of the organ's fastest point: :math:`v\,dt` at most
:data:`~vfix.scenarios.bounds.MAX_CYCLE_MOTION_FRACTION` of the organ's smallest width,
and :math:`v` at most :data:`~vfix.scenarios.bounds.MAX_ORGAN_SPEED_M_S`.

A point :math:`x` of the organ is at :math:`R(t)(x - c) + c + D(t)`, so its speed is at
most :math:`|\dot D| + |\omega|\,r` with :math:`r` the farthest distance of the organ from
the rotation's centre :math:`c` (the pivot; the base origin for a trajectory). For
breathing and a pulse both :math:`\dot D` and :math:`\omega` are :math:`\dot s` times a
constant, and :math:`|\dot s| = 2n\pi f |\sin^{2n-1}x \cos x|` peaks where
:math:`\tan^2 x = 2n - 1`, at :math:`2n\pi f \sqrt{(2n-1)^{2n-1} / (2n)^{2n}}`
(:math:`\pi f` for a pulse). A trajectory moves at a constant twist between samples.
"""

from __future__ import annotations

import math

import numpy as np

from vfix.errors import ScenarioError
from vfix.geometry.convex_hull import ConvexHull
from vfix.geometry.mesh_thickness import least_normal_chord
from vfix.geometry.shapes import Box, Capsule, ConvexMesh, Ellipsoid, Shape, Sphere
from vfix.geometry.triangle_mesh import TriangleMesh
from vfix.scenarios.bounds import (
    MAX_CYCLE_MOTION_FRACTION,
    MAX_LATENCY_S,
    MAX_ORGAN_SPEED_M_S,
    check_range,
)
from vfix.scenarios.organ_motion import OrganMotionDef


def peak_speed(motion: OrganMotionDef, shape: Shape) -> tuple[float, str]:
    """An upper bound of the speed of any point of ``shape`` moving with ``motion``
    [m/s] (exact without rotation), and the keys that set it.
    """
    if motion.kind == "trajectory":
        return _trajectory_speed(motion.samples, _reach(shape, np.zeros(3)))
    n = motion.profile_power
    s_dot = (
        2
        * n
        * math.pi
        * motion.frequency_hz
        * math.sqrt((2 * n - 1) ** (2 * n - 1) / (2 * n) ** (2 * n))
    )
    speed = s_dot * (motion.amplitude_m + abs(motion.angle_rad) * _reach(shape, motion.pivot_m))
    keys = "amplitude_m, frequency_hz, profile_power" + (
        ", angle_rad, pivot_m" if motion.angle_rad else ""
    )
    return speed, keys


def _trajectory_speed(samples: np.ndarray, reach_m: float) -> tuple[float, str]:
    """The fastest sample interval's bound and ``samples`` rows naming it."""
    dt = np.diff(samples[:, 0])
    step = np.linalg.norm(np.diff(samples[:, 1:4], axis=0), axis=1)
    q = samples[:, 4:]
    cos_half = np.clip(np.abs(np.sum(q[:-1] * q[1:], axis=1)), 0.0, 1.0)
    angle = 2 * np.arccos(cos_half)  # the slerp's (shortest) rotation between the rows
    speeds = (step + angle * reach_m) / dt
    k = int(np.argmax(speeds))
    return float(
        speeds[k]
    ), f"samples rows {k} and {k + 1} (t = {samples[k, 0]:g} s, {samples[k + 1, 0]:g} s)"


def _reach(shape: Shape, center: np.ndarray) -> float:
    """Farthest distance of a point of ``shape`` from ``center`` [m] (an upper bound)."""
    return float(np.linalg.norm(shape.center_in_base - center)) + shape.bounding_radius


def smallest_width(shape: Shape) -> float:
    """The shape's smallest width [m]: its thickness in its thinnest direction.

    Exact for a box, sphere, capsule and ellipsoid. A convex mesh's is the least width
    over its hull's face normals, which misses a least width between two edges (a flat
    tetrahedron's is then up to about twice the true one). A non-convex
    :class:`TriangleMesh` can be far thinner than its hull (an L-shaped plate of 1 mm
    walls has a 43 mm hull width), so its width is the least of the hull's and of its
    thinnest wall, the least inward normal chord
    (:func:`~vfix.geometry.mesh_thickness.least_normal_chord`, whose docstring shows it
    does not overestimate a wall); a shape of the caller's own gets the same from its
    signed distance (:func:`_traced_chord`).
    """
    if isinstance(shape, Box):
        return 2 * float(np.min(shape.half_extents))
    if isinstance(shape, Sphere | Capsule):
        return 2 * float(shape.radius)
    if isinstance(shape, Ellipsoid):
        return 2 * float(np.min(shape.radii))
    if isinstance(shape, ConvexMesh):
        return _hull_width(shape.hull)
    if isinstance(shape, TriangleMesh):
        hull_width = _hull_width(ConvexHull.from_points(shape.vertices))
        return least_normal_chord(shape.vertices, shape.faces, shape.normals, hull_width)
    # a shape of the caller's own: its surface stands for it, and may be non-convex too
    surface = shape.sample_surface(2000, np.random.default_rng(0))
    hull_width = _hull_width(ConvexHull.from_points(shape.to_shape(surface)))
    return min(hull_width, _traced_chord(shape, surface, hull_width))


def _traced_chord(shape: Shape, surface: np.ndarray, upper_m: float) -> float:
    """The least inward normal chord from the ``surface`` points [m] of a shape known by
    its signed distance only, at most ``upper_m``.

    The normal is the distance's gradient (central differences); the march inward steps
    by the distance to the surface, which with a distance that is exact (or an
    underestimate) never steps past the exit, so each chord found is at most the true
    one. A point whose first step is not inside (an edge's ill-defined normal) is left
    out, as is one still inside after the steps.
    """
    h = 1e-6 * max(upper_m, 1e-6)
    grad = np.stack(
        [shape.signed_distance(surface + e) - shape.signed_distance(surface - e)
         for e in np.eye(3) * h],
        axis=1,
    )  # fmt: skip
    norm = np.linalg.norm(grad, axis=1)
    keep = np.isfinite(norm) & (norm > 0)
    p, d = surface[keep], -grad[keep] / norm[keep, None]
    t = np.full(len(p), 2 * h)
    inside = shape.signed_distance(p + t[:, None] * d) < 0
    p, d, t = p[inside], d[inside], t[inside]
    done = np.zeros(len(p), bool)
    for _ in range(400):
        sd = shape.signed_distance(p + t[:, None] * d)
        done |= (sd >= -h) | (t >= upper_m)
        if done.all():
            break
        t = np.where(done, t, t + np.maximum(-sd, h))
    chords = t[done]
    return float(min(upper_m, chords.min())) if len(chords) else upper_m


def _hull_width(hull: ConvexHull) -> float:
    """The least width of ``hull`` over its face normals [m] (:func:`smallest_width`)."""
    return float(np.min(hull.offsets - np.min(hull.normals @ hull.vertices.T, axis=1)))


def check_organ_motion(
    name: str, motion: OrganMotionDef, shape: Shape, dt_s: float, where: str
) -> None:
    """Refuse a motion the judge could miss between cycles of ``dt_s`` [s], one faster
    than :data:`MAX_ORGAN_SPEED_M_S`, or a tracking latency over :data:`MAX_LATENCY_S`.

    Raises:
        ScenarioError: Naming ``where``, the organ, the keys, the peak speed and the limit.
    """
    what = f"{where}: organ {name!r}"
    check_range(motion.latency_s, f"{what}: motion.latency_s", 0.0, MAX_LATENCY_S, unit="s")
    speed, keys = peak_speed(motion, shape)
    width = smallest_width(shape)
    per_cycle = MAX_CYCLE_MOTION_FRACTION * width / dt_s
    limit = min(per_cycle, MAX_ORGAN_SPEED_M_S)
    if not speed <= limit:  # NaN too
        raise ScenarioError(
            f"{what}: its motion ({motion.kind}: {keys}) reaches {speed:.3g} m/s, over "
            f"{limit:.3g} m/s: an organ moves at most {MAX_CYCLE_MOTION_FRACTION:g} of its "
            f"smallest width ({width * 1e3:.3g} mm) per control cycle (dt_s = {dt_s:g} s: "
            f"{per_cycle:.3g} m/s), else the judge can miss it passing through the "
            f"instrument between two cycles, and at most {MAX_ORGAN_SPEED_M_S:g} m/s; lower "
            "the amplitude, rotation or frequency (a trajectory: move less between samples)"
        )
