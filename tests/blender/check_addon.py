# Runs inside Blender (`blender -b --factory-startup --python tests/blender/check_addon.py -- BAKE`,
# from tests/python/test_blender.py): installs tools/blender/surge_bake.py the way a user does
# (Preferences > Add-ons > Install, then enable), loads the bake folder BAKE as particles and as
# a surface, and checks after `frame_set(k)` that the object holds frame k: the vertex count and
# positions (and velocities) of frame_k.ply, the vertex and face counts of mesh_k.obj. The files
# are read here by code of this script's own, not by the add-on's readers. Exits 1 on a mismatch.

import os
import struct
import sys
import traceback

import bpy

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def ply_points(path):
    """(count, [x y z ...], [vx vy vz ...]) of one of Surge's binary PLY frames."""
    with open(path, "rb") as f:
        data = f.read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").split("\n")
    count = next(int(l.split()[2]) for l in header if l.startswith("element vertex"))
    names = [l.split()[2] for l in header if l.startswith("property float")]
    assert "format binary_little_endian 1.0" in header, path
    values = struct.unpack_from(f"<{len(names) * count}f", data, end)
    n = len(names)
    column = lambda keys: [values[i * n + names.index(k)] for i in range(count) for k in keys]
    return count, column("xyz"), column(("vx", "vy", "vz"))


def obj_counts(path):
    """(vertices, faces) of an OBJ file."""
    v = f = 0
    with open(path) as file:
        for line in file:
            v += line.startswith("v ")
            f += line.startswith("f ")
    return v, f


def check(bake):
    frames = sorted(int(n[6:12]) for n in os.listdir(bake) if n.startswith("frame_"))
    assert len(frames) >= 3, f"{bake}: {frames}"
    bpy.ops.preferences.addon_install(filepath=os.path.join(ROOT, "tools", "blender", "surge_bake.py"))
    bpy.ops.preferences.addon_enable(module="surge_bake")
    assert hasattr(bpy.ops.import_scene, "surge_bake"), "the add-on registered no import operator"

    result = bpy.ops.import_scene.surge_bake(directory=bake, mode="PARTICLES")
    assert result == {"FINISHED"}, result
    particles = bpy.data.objects["Surge particles"]
    scene = bpy.context.scene
    assert (scene.frame_start, scene.frame_end) == (frames[0], frames[-1])
    for k in reversed(frames):
        scene.frame_set(k)
        count, positions, velocities = ply_points(os.path.join(bake, f"frame_{k:06}.ply"))
        mesh = particles.data
        assert len(mesh.vertices) == count, (k, len(mesh.vertices), count)
        co = [0.0] * (3 * count)
        mesh.vertices.foreach_get("co", co)
        # Blender stores float32 as Surge wrote it: equal to the bit.
        assert co == positions, f"frame {k}: positions differ"
        vel = [0.0] * (3 * count)
        mesh.attributes["velocity"].data.foreach_get("vector", vel)
        assert vel == velocities, f"frame {k}: velocities differ"
    print(f"check_addon: particles of {len(frames)} frames match")

    result = bpy.ops.import_scene.surge_bake(directory=bake, mode="SURFACE")
    assert result == {"FINISHED"}, result
    surface = bpy.data.objects["Surge surface"]
    for k in frames:
        scene.frame_set(k)
        v, f = obj_counts(os.path.join(bake, f"mesh_{k:06}.obj"))
        assert (len(surface.data.vertices), len(surface.data.polygons)) == (v, f), (k, v, f)
        assert len(surface.data.vertices) > 0
    print(f"check_addon: surface meshes of {len(frames)} frames match")

    # The particles object follows the timeline too while the surface is there.
    scene.frame_set(frames[0])
    assert len(particles.data.vertices) == ply_points(os.path.join(bake, f"frame_{frames[0]:06}.ply"))[0]

    # A folder that is not there: the operator reports an error naming it (in the background an
    # error report raises RuntimeError).
    nowhere = os.path.join(bake, "nowhere")
    try:
        bpy.ops.import_scene.surge_bake(directory=nowhere, mode="PARTICLES")
    except RuntimeError as e:
        assert nowhere in str(e), e
    else:
        raise AssertionError("importing a missing folder succeeded")


try:
    check(sys.argv[sys.argv.index("--") + 1])
except Exception:
    traceback.print_exc()
    sys.exit(1)
print("check_addon: ok")
