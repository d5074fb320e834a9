"""The TOML keys of each organ shape: what the loader reads and the writer writes."""

from __future__ import annotations

from vfix.geometry import Box, Capsule, ConvexMesh, Ellipsoid, Shape, Sphere

#: Per shape: its size keys (TOML key -> shape constructor argument and attribute).
SHAPE_KEYS: dict[str, dict[str, str]] = {
    "box": {"half_extents_m": "half_extents"},
    "sphere": {"radius_m": "radius"},
    "ellipsoid": {"radii_m": "radii"},
    "capsule": {"radius_m": "radius", "half_length_m": "half_length"},
    "convex_mesh": {"vertices_m": "vertices"},
    "mesh": {"mesh_file": "path"},  # a closed triangle mesh file, relative to the scenario
}

#: The analytic shapes' classes (``"mesh"`` is read from its file).
SHAPE_CLASSES: dict[str, type[Shape]] = {
    "box": Box,
    "sphere": Sphere,
    "ellipsoid": Ellipsoid,
    "capsule": Capsule,
    "convex_mesh": ConvexMesh,
}
