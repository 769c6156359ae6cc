"""`surge export DIR --usd FILE.usda` read back with Pixar's USD library (usd-core).

Bakes tests/data/usd_export.toml (3 frames after frame 0, with surface meshes, a static box, a
keyframed cylinder and a static mesh obstacle) with the surge binary named by SURGE_BIN, exports it with its scene, opens
the stage with pxr.Usd and checks it against files read without Surge: the PLY frames with
plyfile, the OBJ meshes parsed here, and the obstacle poses computed here from the scene's
keyframes with the interpolation crates/surge-core/src/obstacle.rs documents (position and Euler
angles linear between keyframes, held before the first and after the last; R = Rz(c) Ry(b) Rx(a)).
"""

import math
import os
import subprocess
import tomllib
from pathlib import Path

import numpy as np
import pytest
from plyfile import PlyData
from pxr import Gf, Usd, UsdGeom

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "tests" / "data" / "usd_export.toml"
FRAMES = 3


def surge(*args):
    """Runs the surge binary, failing the test with its output when it fails."""
    binary = os.environ.get("SURGE_BIN", str(ROOT / "target" / "release" / "surge"))
    result = subprocess.run(
        [binary, *map(str, args)], cwd=ROOT, capture_output=True, text=True
    )
    assert result.returncode == 0, f"surge {args}: {result.returncode}\n{result.stderr}"
    return result


@pytest.fixture(scope="module")
def bake(tmp_path_factory):
    """The bake directory and its stage (exported with --scene)."""
    tmp = tmp_path_factory.mktemp("usd")
    out = tmp / "bake"
    surge("run", SCENE, "--out", out, "--backend", "cpu", "--frames", FRAMES, "--mesh", "--quiet")
    stage_path = tmp / "bake.usda"
    surge("export", out, "--usd", stage_path, "--scene", SCENE)
    stage = Usd.Stage.Open(str(stage_path))
    assert stage, f"cannot open {stage_path}"
    return out, stage


def test_stage_metadata(bake):
    _, stage = bake
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert stage.GetTimeCodesPerSecond() == 30.0
    assert stage.GetFramesPerSecond() == 30.0
    assert stage.GetStartTimeCode() == 0.0
    assert stage.GetEndTimeCode() == float(FRAMES)
    assert stage.GetDefaultPrim().GetPath() == "/Surge"
    assert stage.GetDefaultPrim().IsA(UsdGeom.Xform)


def read_ply(path):
    vertex = PlyData.read(str(path))["vertex"]
    positions = np.stack([vertex["x"], vertex["y"], vertex["z"]], axis=1)
    velocities = np.stack([vertex["vx"], vertex["vy"], vertex["vz"]], axis=1)
    return positions.astype(np.float32), velocities.astype(np.float32)


def test_particles_equal_the_ply_frames(bake):
    out, stage = bake
    points = UsdGeom.Points(stage.GetPrimAtPath("/Surge/Particles"))
    assert points
    assert points.GetPointsAttr().GetTimeSamples() == list(map(float, range(FRAMES + 1)))
    for k in range(FRAMES + 1):
        positions, velocities = read_ply(out / f"frame_{k:06d}.ply")
        got = np.array(points.GetPointsAttr().Get(k), dtype=np.float32)
        assert got.shape == positions.shape and got.shape[0] > 0
        assert np.array_equal(got, positions), f"frame {k} positions"
        got_v = np.array(points.GetVelocitiesAttr().Get(k), dtype=np.float32)
        assert np.array_equal(got_v, velocities), f"frame {k} velocities"
        widths = np.array(points.GetWidthsAttr().Get(k), dtype=np.float32)
        # The particle spacing: cell_size / particles_per_cell^(1/3) = 0.01 / 2.
        assert widths.shape == (positions.shape[0],)
        assert np.all(widths == np.float32(0.005))
        lo, hi = np.array(points.GetExtentAttr().Get(k))
        assert np.all(lo <= positions.min(axis=0)) and np.all(hi >= positions.max(axis=0))


def parse_obj(path):
    """Vertex and triangle counts of an OBJ, parsed here."""
    vertices = faces = 0
    for line in Path(path).read_text().splitlines():
        if line.startswith("v "):
            vertices += 1
        elif line.startswith("f "):
            faces += 1
            assert len(line.split()) == 4, line
    return vertices, faces


def test_surface_equals_the_obj_meshes(bake):
    out, stage = bake
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Surge/Surface"))
    assert mesh
    assert mesh.GetSubdivisionSchemeAttr().Get() == UsdGeom.Tokens.none
    for k in range(FRAMES + 1):
        vertices, faces = parse_obj(out / f"mesh_{k:06d}.obj")
        assert faces > 0
        counts = mesh.GetFaceVertexCountsAttr().Get(k)
        assert len(counts) == faces and set(counts) == {3}, f"frame {k}"
        indices = np.array(mesh.GetFaceVertexIndicesAttr().Get(k))
        assert len(indices) == 3 * faces
        assert len(mesh.GetPointsAttr().Get(k)) == vertices
        assert indices.min() >= 0 and indices.max() < vertices
        assert len(mesh.GetNormalsAttr().Get(k)) == vertices
        assert mesh.GetNormalsInterpolation() == UsdGeom.Tokens.vertex


def euler_matrix(degrees):
    """R = Rz(c) Ry(b) Rx(a), column vectors (crates/surge-core/src/obstacle.rs)."""
    a, b, c = (math.radians(d) for d in degrees)
    rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    rz = np.array([[math.cos(c), -math.sin(c), 0], [math.sin(c), math.cos(c), 0], [0, 0, 1]])
    return rz @ ry @ rx


def placement(obstacle, t):
    """Position and Euler angles at time t: linear between keyframes, held outside them."""
    keys = obstacle.get("keyframe", [])
    if not keys:
        return obstacle.get("center", [0, 0, 0]), obstacle.get("rotation", [0, 0, 0])
    if t <= keys[0]["time"]:
        return keys[0]["position"], keys[0]["rotation"]
    if t >= keys[-1]["time"]:
        return keys[-1]["position"], keys[-1]["rotation"]
    for a, b in zip(keys, keys[1:]):
        if a["time"] <= t < b["time"]:
            s = (t - a["time"]) / (b["time"] - a["time"])
            lerp = lambda x, y: [x[i] + s * (y[i] - x[i]) for i in range(3)]
            return lerp(a["position"], b["position"]), lerp(a["rotation"], b["rotation"])
    raise AssertionError("unreachable")


def expected_matrix(obstacle, t, scale=(1.0, 1.0, 1.0)):
    """The local-to-world matrix USD should compute (row vectors: p' = p M)."""
    position, rotation = placement(obstacle, t)
    m = np.eye(4)
    m[:3, :3] = (euler_matrix(rotation) @ np.diag(scale)).T
    m[3, :3] = position
    return m


def test_obstacles_follow_the_keyframes(bake):
    _, stage = bake
    scene = tomllib.loads(SCENE.read_text())
    fps = scene["time"]["fps"]
    box, cylinder, mesh = scene["obstacle"]

    cube = stage.GetPrimAtPath("/Surge/Obstacles/obstacle_0")
    assert cube.IsA(UsdGeom.Cube)
    assert UsdGeom.Cube(cube).GetSizeAttr().Get() == 1.0
    got = np.array(UsdGeom.Xformable(cube).ComputeLocalToWorldTransform(0))
    np.testing.assert_allclose(got, expected_matrix(box, 0.0, box["size"]), atol=1e-6)

    prim = stage.GetPrimAtPath("/Surge/Obstacles/obstacle_1")
    assert prim.IsA(UsdGeom.Cylinder)
    geom = UsdGeom.Cylinder(prim)
    assert geom.GetAxisAttr().Get() == "Y"
    assert geom.GetRadiusAttr().Get() == pytest.approx(cylinder["radius"])
    assert geom.GetHeightAttr().Get() == pytest.approx(cylinder["height"])
    xformable = UsdGeom.Xformable(prim)
    assert xformable.TransformMightBeTimeVarying()
    for k in range(FRAMES + 1):
        got = np.array(xformable.ComputeLocalToWorldTransform(Usd.TimeCode(k)))
        np.testing.assert_allclose(
            got, expected_matrix(cylinder, k / fps), atol=1e-6, err_msg=f"frame {k}"
        )
    # Frames 1 and 2 lie between the keyframes, so the motion really is interpolated there.
    p1, _ = placement(cylinder, 1 / fps)
    assert cylinder["keyframe"][0]["position"] != p1 != cylinder["keyframe"][1]["position"]
    # A point of the cylinder (its top rim) lands where the simulation's pose puts it.
    local = Gf.Vec3d(cylinder["radius"], 0.5 * cylinder["height"], 0.0)
    world = xformable.ComputeLocalToWorldTransform(2).Transform(local)
    position, rotation = placement(cylinder, 2 / fps)
    expect = euler_matrix(rotation) @ np.array(local) + np.array(position)
    np.testing.assert_allclose(np.array(world), expect, atol=1e-6)


def test_mesh_obstacles_are_their_scaled_obj(bake):
    _, stage = bake
    scene = tomllib.loads(SCENE.read_text())
    obstacle = scene["obstacle"][2]
    obj = SCENE.parent / obstacle["file"]
    vertices = [
        [float(x) * obstacle["scale"] for x in line.split()[1:4]]
        for line in obj.read_text().splitlines()
        if line.startswith("v ")
    ]
    polygons = [line for line in obj.read_text().splitlines() if line.startswith("f ")]
    triangles = sum(len(p.split()) - 3 for p in polygons)

    prim = stage.GetPrimAtPath("/Surge/Obstacles/obstacle_2")
    assert prim.IsA(UsdGeom.Mesh)
    mesh = UsdGeom.Mesh(prim)
    points = np.array(mesh.GetPointsAttr().Get(), dtype=np.float32)
    # The same vertex set (welded), in the file's coordinates times `scale`.
    assert sorted(map(tuple, points.tolist())) == sorted(
        tuple(np.float32(v).item() for v in p) for p in vertices
    )
    assert list(mesh.GetFaceVertexCountsAttr().Get()) == [3] * triangles
    got = np.array(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(0))
    np.testing.assert_allclose(got, expected_matrix(obstacle, 0.0), atol=1e-6)
