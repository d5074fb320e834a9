"""TriangleMesh: exact signed distances (against Box), mesh input errors, decomposition."""

import numpy as np
import pytest

from vfix.errors import (
    DegenerateMeshError,
    MeshError,
    MeshFileError,
    MeshNotWatertightError,
    ScenarioError,
)
from vfix.fixtures.convex_decomposition import DecompositionSettings, cache_key, decompose
from vfix.geometry import Box, TriangleMesh
from vfix.geometry.shapes import rotation_from_quaternion
from vfix.scenarios import loads_scenario

MESHES = "scenarios/meshes"

_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
# Outward triangles of the cube [-1, 1]^3 over _CORNERS (index = 4 x + 2 y + z).
_CUBE_FACES = np.array(
    [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
     [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
)  # fmt: skip


def _box_mesh(h, **pose):
    return TriangleMesh(_CORNERS * h, _CUBE_FACES, name="box", **pose)


def test_signed_distance_equals_box_exactly():
    h = np.array([0.03, 0.02, 0.01])
    pose = dict(
        center_in_base=[0.4, 0.1, 0.05],
        R_base_shape=rotation_from_quaternion([0.9, 0.1, 0.3, -0.2]),
    )
    mesh, box = _box_mesh(h, **pose), Box(half_extents=h, **pose)
    p = np.random.default_rng(0).uniform(-0.06, 0.06, size=(3000, 3)) + pose["center_in_base"]
    np.testing.assert_allclose(mesh.signed_distance(p), box.signed_distance(p), atol=1e-12)
    assert mesh.volume_m3 == pytest.approx(8 * h.prod(), rel=1e-12)
    assert np.array_equal(mesh.contains(p), box.signed_distance(p) <= 0.0)


def test_reversed_faces_are_turned_outward():
    mesh = TriangleMesh(_CORNERS * 0.02, _CUBE_FACES[:, ::-1], name="inside-out")
    assert mesh.signed_distance(np.zeros((1, 3)))[0] == pytest.approx(-0.02)


def test_concave_mesh_sign_and_capsule_distance():
    mesh = TriangleMesh.from_file(f"{MESHES}/duodenum.obj")
    # The C's centre is outside (the concavity), points on its centreline inside.
    centre_line = 0.04 * np.array([[np.cos(a), np.sin(a), 0.0] for a in np.deg2rad([90, 180, 270])])
    assert mesh.signed_distance(np.zeros((1, 3)))[0] > 0.025
    assert np.all(mesh.signed_distance(centre_line) < -0.010)
    # A vertical capsule through the centre clears the organ by R - r - radius.
    d = mesh.capsule_distance([0, 0, -0.05], [0, 0, 0.05], 0.004)
    assert d == pytest.approx(0.04 - 0.011 - 0.004, abs=1e-3)
    assert mesh.capsule_distance([0, 0.04, -0.05], [0, 0.04, 0.05], 0.004) < 0.0
    x = mesh.sample_surface(500, np.random.default_rng(1))
    assert np.abs(mesh.signed_distance(x)).max() < 1e-12


def test_mesh_errors_say_how_to_fix(tmp_path):
    with pytest.raises(MeshFileError, match="does not exist"):
        TriangleMesh.from_file(tmp_path / "missing.stl")
    with pytest.raises(MeshFileError, match="is a directory"):
        TriangleMesh.from_file(tmp_path)
    (tmp_path / "organ.xyz").write_text("0 0 0\n")
    with pytest.raises(MeshFileError, match="convert it to one of"):
        TriangleMesh.from_file(tmp_path / "organ.xyz")
    (tmp_path / "empty.obj").write_text("# nothing\n")
    with pytest.raises(DegenerateMeshError, match="no triangles"):
        TriangleMesh.from_file(tmp_path / "empty.obj")
    with pytest.raises(MeshNotWatertightError, match="fill_holes") as e:
        TriangleMesh(_CORNERS * 0.02, _CUBE_FACES[:-1])
    assert "2 edge(s)" in str(e.value) or "edge(s)" in str(e.value)
    flipped = _CUBE_FACES.copy()
    flipped[0] = flipped[0, ::-1]
    with pytest.raises(MeshNotWatertightError, match="inconsistent winding"):
        TriangleMesh(_CORNERS * 0.02, flipped)
    bad = _CORNERS * 0.02
    bad[3, 1] = np.nan
    with pytest.raises(DegenerateMeshError, match="NaN"):
        TriangleMesh(bad, _CUBE_FACES)
    with pytest.raises(DegenerateMeshError, match=">= 4"):
        TriangleMesh(_CORNERS, _CUBE_FACES[:3])
    flat = _CORNERS * [0.02, 0.02, 1e-9]
    with pytest.raises(DegenerateMeshError, match="units"):
        TriangleMesh(flat, _CUBE_FACES)
    assert issubclass(MeshNotWatertightError, MeshError)


def test_scenario_with_a_bad_mesh_file_is_a_scenario_error(tmp_path):
    with open("scenarios/nonconvex_kidney.toml") as fh:
        text = fh.read()
    with pytest.raises(ScenarioError, match="does not exist"):
        loads_scenario(text, source=tmp_path / "s.toml")  # meshes/ is not beside it


def test_decomposition_is_deterministic_and_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("VFIX_CACHE_DIR", str(tmp_path / "user"))
    # A small concave mesh (an L of two boxes would need a hand mesh; the kidney at a
    # coarse resolution is cheap enough).
    mesh = TriangleMesh.from_file(f"{MESHES}/kidney.obj")
    settings = DecompositionSettings(threshold=0.2, max_pieces=4, resolution=500)
    first = decompose(mesh, settings, write_dir=tmp_path / "a")
    again = decompose(mesh, settings, write_dir=tmp_path / "b")  # computed afresh
    assert len(first) == len(again) >= 2
    assert all(np.array_equal(a, b) for a, b in zip(first, again, strict=True))
    key = cache_key(mesh, settings)
    assert (tmp_path / "a" / f"kidney.{key}.json").is_file()
    assert cache_key(mesh, DecompositionSettings(threshold=0.2, max_pieces=4, seed=1)) != key
    cached = decompose(mesh, settings, cache_dirs=[tmp_path / "a"], write_dir=tmp_path / "c")
    assert not (tmp_path / "c").exists()  # read, not recomputed
    assert all(np.array_equal(a, b) for a, b in zip(first, cached, strict=True))
