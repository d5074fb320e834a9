r"""Triangle meshes of a compiled MuJoCo model's geoms, in each geom's own frame.

The browser draws what MuJoCo simulates: every visible geom of the scene (arm capsules,
instrument, trocar, body wall, organs, floor) becomes one mesh, placed each frame at the
geom's pose :math:`(x_g, R_g)` from ``data.geom_xpos`` / ``geom_xmat``. Fixtures are not
taken from here: their geoms are pre-allocated and hidden, and fixtures marked live have
none, so the viewer draws the live :class:`~vfix.fixtures.FixtureSet` instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

#: Geoms whose name starts with this are fixtures (drawn from the fixture set).
FIXTURE_PREFIX = "fixture/"
#: Side of a plane geom drawn when MuJoCo's size is 0 (infinite) [m].
INFINITE_PLANE_M = 1.0
_T = mujoco.mjtGeom


@dataclass(frozen=True)
class GeomMesh:
    """One geom as a triangle mesh in its own frame.

    Attributes:
        geom_id: MuJoCo geom id; ``name`` its name (or ``geom<id>``).
        vertices: (V, 3) vertices in the geom frame [m]; ``faces`` (F, 3) triangles.
        rgba: Colour, components in [0, 1].
        moves: Whether its pose can change (a body with joints or a mocap body above it).
    """

    geom_id: int
    name: str
    vertices: np.ndarray
    faces: np.ndarray
    rgba: tuple[float, float, float, float]
    moves: bool


def uv_sphere(radius: float, half_length: float = 0.0, n: int = 16):
    r"""A sphere of ``radius`` [m] as (vertices, faces), ``n`` (even) rings; with
    ``half_length`` :math:`h > 0` the upper hemisphere is shifted by :math:`+h` along z and
    the lower one by :math:`-h`, which makes a capsule (the band between the two copies
    of the equator is its cylinder).
    """
    rings = []
    for i in (*range(n // 2 + 1), *range(n // 2, n + 1)):  # the equator twice
        theta = np.pi * i / n  # from the north pole
        shift = half_length if len(rings) <= n // 2 else -half_length
        phi = 2 * np.pi * np.arange(n) / n
        r = radius * np.sin(theta)
        z = np.full(n, radius * np.cos(theta) + shift)
        rings.append(np.column_stack([r * np.cos(phi), r * np.sin(phi), z]))
    faces = []
    for i in range(len(rings) - 1):
        for j in range(n):
            a, b = i * n + j, i * n + (j + 1) % n
            faces += [(a, a + n, b), (b, a + n, b + n)]
    return np.concatenate(rings), np.array(faces, dtype=np.int64)


def cylinder(radius: float, half_length: float, n: int = 24):
    """A closed cylinder along z, (vertices, faces) [m]."""
    phi = 2 * np.pi * np.arange(n) / n
    ring = np.column_stack([radius * np.cos(phi), radius * np.sin(phi)])
    v = np.concatenate(
        [np.column_stack([ring, np.full(n, -half_length)]),
         np.column_stack([ring, np.full(n, half_length)]),
         [[0, 0, -half_length], [0, 0, half_length]]]
    )  # fmt: skip
    faces = []
    for j in range(n):
        k = (j + 1) % n
        faces += [(j, k, n + j), (k, n + k, n + j), (2 * n, k, j), (2 * n + 1, n + j, n + k)]
    return v, np.array(faces, dtype=np.int64)


def box(half_extents: np.ndarray):
    """A box of ``half_extents`` [m] (3,), (vertices, faces)."""
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    faces = [
        (0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
        (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3),
    ]  # fmt: skip
    return corners * np.asarray(half_extents, float), np.array(faces, dtype=np.int64)


def geom_mesh_local(model: mujoco.MjModel, g: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The geom ``g``'s triangle mesh in its own frame, or None for types not drawn
    (height fields, SDFs).
    """
    kind, size = int(model.geom_type[g]), np.array(model.geom_size[g], float)
    if kind == _T.mjGEOM_SPHERE:
        return uv_sphere(size[0])
    if kind == _T.mjGEOM_CAPSULE:
        return uv_sphere(size[0], size[1])
    if kind == _T.mjGEOM_ELLIPSOID:
        v, f = uv_sphere(1.0)
        return v * size, f
    if kind == _T.mjGEOM_CYLINDER:
        return cylinder(size[0], size[1])
    if kind == _T.mjGEOM_BOX:
        return box(size)
    if kind == _T.mjGEOM_PLANE:
        half = [s if s > 0 else INFINITE_PLANE_M for s in size[:2]]
        return box([half[0], half[1], 1e-4])
    if kind == _T.mjGEOM_MESH:
        m = int(model.geom_dataid[g])
        v0, nv = model.mesh_vertadr[m], model.mesh_vertnum[m]
        f0, nf = model.mesh_faceadr[m], model.mesh_facenum[m]
        return np.array(model.mesh_vert[v0 : v0 + nv], float), np.array(
            model.mesh_face[f0 : f0 + nf], dtype=np.int64
        )
    return None


def _moves(model: mujoco.MjModel, g: int) -> bool:
    body = int(model.geom_bodyid[g])
    while body > 0:
        if model.body_jntnum[body] > 0 or model.body_mocapid[body] >= 0:
            return True
        body = int(model.body_parentid[body])
    return False


def scene_meshes(model: mujoco.MjModel) -> tuple[GeomMesh, ...]:
    """Every visible geom of ``model`` but the fixtures', as meshes (geom-id order)."""
    out = []
    for g in range(model.ngeom):
        name = model.geom(g).name or f"geom{g}"
        rgba = tuple(float(c) for c in model.geom_rgba[g])
        if name.startswith(FIXTURE_PREFIX) or rgba[3] == 0.0:
            continue
        mesh = geom_mesh_local(model, g)
        if mesh is not None:
            out.append(GeomMesh(g, name, mesh[0], mesh[1], rgba, _moves(model, g)))
    return tuple(out)


def geom_quaternions(xmat: np.ndarray) -> np.ndarray:
    """(G, 4) unit quaternions (w, x, y, z) of the (G, 9) row-major rotations ``xmat``."""
    out = np.empty((len(xmat), 4))
    for i, m in enumerate(xmat):
        mujoco.mju_mat2Quat(out[i], np.ascontiguousarray(m, dtype=float))
    return out
