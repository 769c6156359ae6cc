# Surge bake loader for Blender: File > Import > Surge bake (folder) loads the output folder of
# `surge run` (frame_NNNNNN.ply particle frames, mesh_NNNNNN.obj or .ply surface meshes) as one
# animated object whose data follows the timeline.
#
# Install: Edit > Preferences > Add-ons > Install..., pick this file, tick "Import-Export: Surge
# bake". Then File > Import > Surge bake (folder), choose the bake folder and what to show:
# - Particles: a point cloud (a mesh of vertices only) with a per-point `velocity` attribute (m/s);
# - Surface: the meshes of the bake (`surge run --mesh` or `surge mesh`), one mesh per frame.
# Blender frame k shows Surge frame k; frames before the first or after the last hold the nearest.
# The data is read from disk on each frame change (only the frame shown is in memory), so the bake
# folder must stay where it is. Surge's y is up and Blender's z: the object is turned +90 degrees
# about x, so its vertices keep Surge's coordinates (metres) and the world sees the liquid upright.
#
# The readers here are deliberately small: the PLY frames Surge writes (binary little endian, float
# x y z [vx vy vz]) and ASCII PLY, and OBJ `v`/`f` lines; docs/ARCHITECTURE.md describes the files.

import math
import os
import re
import struct

import bpy
from bpy.props import EnumProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

bl_info = {
    "name": "Surge bake",
    "author": "Surge",
    "version": (0, 1, 0),
    "blender": (3, 0, 0),
    "location": "File > Import > Surge bake (folder)",
    "description": "Loads a Surge bake folder as one animated point cloud or mesh sequence",
    "category": "Import-Export",
}

FRAME = re.compile(r"^frame_(\d+)\.ply$")
MESH = re.compile(r"^mesh_(\d+)\.(obj|ply)$")
# Custom properties an object loaded from a bake carries.
PROP_DIR = "surge_bake_dir"
PROP_MODE = "surge_bake_mode"
PROP_SHOWN = "surge_bake_frame"


class BakeError(Exception):
    """A bake folder or one of its files that cannot be read (the message names it)."""


def frames_in(directory, mode):
    """{frame number: file path} of the bake's particle frames ("PARTICLES") or meshes ("SURFACE")."""
    pattern = FRAME if mode == "PARTICLES" else MESH
    found = {}
    try:
        names = os.listdir(directory)
    except OSError as e:
        raise BakeError(f"{directory}: {e.strerror}") from e
    for name in names:
        m = pattern.match(name)
        if m:
            found[int(m.group(1))] = os.path.join(directory, name)
    return found


def read_ply(path):
    """(positions, velocities or None) of a PLY point file: flat lists of floats, three per point."""
    with open(path, "rb") as f:
        data = f.read()
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\n") or end < 0:
        raise BakeError(f"{path}: not a PLY file")
    header = data[:end].decode("ascii", "replace").splitlines()
    body = data[end + len(b"end_header\n"):]
    fmt, count, props, in_vertex = None, 0, [], False
    for line in header:
        words = line.split()
        if not words:
            continue
        if words[0] == "format":
            fmt = words[1]
        elif words[0] == "element":
            in_vertex = words[1] == "vertex"
            if in_vertex:
                count = int(words[2])
        elif words[0] == "property" and in_vertex:
            if words[1] not in ("float", "float32"):
                raise BakeError(f"{path}: vertex property {words[-1]} is {words[1]}, not float")
            props.append(words[-1])
    for axis in ("x", "y", "z"):
        if axis not in props:
            raise BakeError(f"{path}: no vertex property {axis}")
    n = len(props)
    if fmt == "binary_little_endian":
        if len(body) < 4 * n * count:
            raise BakeError(f"{path}: {count} vertices announced, the file is shorter")
        values = struct.unpack_from(f"<{n * count}f", body)
    elif fmt == "ascii":
        values = [float(v) for v in body.split()[: n * count]]
    else:
        raise BakeError(f"{path}: PLY format {fmt} is not supported")
    pick = lambda names: [values[i * n + props.index(p)] for i in range(count) for p in names]
    positions = pick(("x", "y", "z"))
    velocities = pick(("vx", "vy", "vz")) if all(v in props for v in ("vx", "vy", "vz")) else None
    return positions, velocities


def read_obj(path):
    """(vertices, faces) of an OBJ file: a flat float list, three per vertex, and index lists."""
    vertices, faces = [], []
    try:
        with open(path, "r", encoding="utf-8") as f:
            for line in f:
                if line.startswith("v "):
                    vertices.extend(float(w) for w in line.split()[1:4])
                elif line.startswith("f "):
                    faces.append([int(w.split("/")[0]) - 1 for w in line.split()[1:]])
    except (OSError, ValueError) as e:
        raise BakeError(f"{path}: {e}") from e
    return vertices, faces


def read_mesh(path):
    """(vertices, faces) of a bake mesh, OBJ or PLY (a PLY surface has faces, read as OBJ cannot)."""
    if path.endswith(".obj"):
        return read_obj(path)
    raise BakeError(f"{path}: only OBJ surface meshes are loaded; write them with --mesh-format obj")


def fill(mesh, mode, path):
    """Replaces the geometry of `mesh` with the bake file `path`."""
    mesh.clear_geometry()
    if mode == "PARTICLES":
        positions, velocities = read_ply(path)
        mesh.vertices.add(len(positions) // 3)
        mesh.vertices.foreach_set("co", positions)
        attr = mesh.attributes.get("velocity")
        if attr is None:
            attr = mesh.attributes.new("velocity", "FLOAT_VECTOR", "POINT")
        if velocities is not None:
            attr.data.foreach_set("vector", velocities)
    else:
        vertices, faces = read_mesh(path)
        mesh.vertices.add(len(vertices) // 3)
        mesh.vertices.foreach_set("co", vertices)
        mesh.loops.add(sum(len(f) for f in faces))
        mesh.loops.foreach_set("vertex_index", [i for f in faces for i in f])
        mesh.polygons.add(len(faces))
        starts, at = [], 0
        for f in faces:
            starts.append(at)
            at += len(f)
        mesh.polygons.foreach_set("loop_start", starts)
        mesh.polygons.foreach_set("loop_total", [len(f) for f in faces])
    mesh.update()


def show_frame(obj, frame):
    """Loads the bake frame for timeline frame `frame` into `obj` (the nearest one that exists)."""
    directory, mode = obj[PROP_DIR], obj[PROP_MODE]
    frames = frames_in(directory, mode)
    if not frames:
        return
    keys = sorted(frames)
    k = min(max(frame, keys[0]), keys[-1])
    if k not in frames:
        k = max(f for f in keys if f <= k)
    if obj.get(PROP_SHOWN) == k:
        return
    fill(obj.data, mode, frames[k])
    obj[PROP_SHOWN] = k


def load_bake(context, directory, mode):
    """Creates the object of the bake in `directory` ("PARTICLES" or "SURFACE") and sets the scene's
    frame range to the bake's; returns the object."""
    directory = os.path.abspath(directory)
    frames = frames_in(directory, mode)
    if not frames:
        what = "frame_*.ply" if mode == "PARTICLES" else "mesh_*.obj"
        raise BakeError(f"{directory}: no {what} files")
    name = "Surge particles" if mode == "PARTICLES" else "Surge surface"
    mesh = bpy.data.meshes.new(name)
    obj = bpy.data.objects.new(name, mesh)
    obj.rotation_euler = (math.pi / 2, 0.0, 0.0)
    obj[PROP_DIR] = directory
    obj[PROP_MODE] = mode
    context.collection.objects.link(obj)
    scene = context.scene
    scene.frame_start, scene.frame_end = min(frames), max(frames)
    show_frame(obj, scene.frame_current)
    return obj


@bpy.app.handlers.persistent
def on_frame_change(scene, *_):
    """Shows the current frame in every bake object of the scene."""
    for obj in scene.objects:
        if PROP_DIR in obj and obj.type == "MESH":
            try:
                show_frame(obj, scene.frame_current)
            except BakeError as e:
                print(f"Surge bake: {e}")


class ImportSurgeBake(bpy.types.Operator, ImportHelper):
    """Load a Surge bake folder as one animated point cloud or mesh sequence"""

    bl_idname = "import_scene.surge_bake"
    bl_label = "Import Surge bake"
    bl_options = {"REGISTER", "UNDO"}

    directory: StringProperty(subtype="DIR_PATH")
    filter_glob: StringProperty(default="*.ply;*.obj", options={"HIDDEN"})
    mode: EnumProperty(
        name="Show",
        items=(
            ("PARTICLES", "Particles", "Point cloud of frame_*.ply with a velocity attribute"),
            ("SURFACE", "Surface", "Mesh sequence of mesh_*.obj"),
        ),
        default="PARTICLES",
    )

    def execute(self, context):
        try:
            obj = load_bake(context, self.directory, self.mode)
        except BakeError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Loaded {obj.name} from {self.directory}")
        return {"FINISHED"}


def menu_import(self, _context):
    self.layout.operator(ImportSurgeBake.bl_idname, text="Surge bake (folder)")


def register():
    bpy.utils.register_class(ImportSurgeBake)
    bpy.types.TOPBAR_MT_file_import.append(menu_import)
    if on_frame_change not in bpy.app.handlers.frame_change_pre:
        bpy.app.handlers.frame_change_pre.append(on_frame_change)


def unregister():
    if on_frame_change in bpy.app.handlers.frame_change_pre:
        bpy.app.handlers.frame_change_pre.remove(on_frame_change)
    bpy.types.TOPBAR_MT_file_import.remove(menu_import)
    bpy.utils.unregister_class(ImportSurgeBake)


if __name__ == "__main__":
    register()
