//! One USD stage per bake, as USDA text (`surge export DIR --usd FILE.usda`, README.md): the
//! particles of every frame as a time-sampled `UsdGeom.Points`, the surface meshes (when the bake
//! has them) as a time-sampled `UsdGeom.Mesh`, and the scene's obstacles as `Cube`, `Sphere`,
//! `Cylinder` or `Mesh` prims whose `translate` and `orient` ops are sampled at every frame from
//! the simulation's own keyframe interpolation ([`Obstacle::placement_at`]).
//!
//! # Layout
//! ```text
//! /Surge                      Xform, the default prim
//! /Surge/Particles            Points: points, velocities, widths, extent (time-sampled)
//! /Surge/Surface              Mesh: points, normals, faceVertexCounts, faceVertexIndices, extent
//! /Surge/Obstacles/obstacle_N Cube (size 1, scaled to the box), Sphere, Cylinder or Mesh
//! ```
//! Time code k is frame k; `timeCodesPerSecond` and `framesPerSecond` are the bake's frame rate,
//! `metersPerUnit` is 1 and `upAxis` is `Y`, as in the simulation.
//!
//! # Streaming
//! USDA groups the time samples of one attribute together, while a bake is read frame by frame.
//! [`UsdWriter`] therefore appends each attribute's samples to its own temporary file beside the
//! output as each frame comes in (one frame in memory at a time), and [`UsdWriter::finish`]
//! assembles the stage by copying those files in order into the output, written atomically
//! ([`crate::write_atomic`]'s temporary, fsync and rename). The temporaries are removed in every
//! case, when the writer is dropped unfinished too.
//!
//! Floats are written with Rust's shortest round-trip formatting, so every `f32` of a frame reads
//! back bit for bit; NaN is written `nan` and infinities `inf` / `-inf`, as USDA spells them.

use std::fmt::Write as _;
use std::fs::{self, File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use glam::{DQuat, Vec3};
use surge_core::obstacle::rotation_matrix;
use surge_core::{Axis, Obstacle, ObstacleShape};

use crate::IoError;
use crate::atomic::{temp_path, write_atomic_with};
use crate::surface::Mesh;

/// The only file extension [`UsdWriter`] writes (text USD).
pub const USDA_EXTENSION: &str = "usda";

/// What a stage holds besides the frames: fixed before the first frame.
#[derive(Clone, Debug, PartialEq)]
pub struct StageSettings {
    /// Frames per second of the bake: `timeCodesPerSecond` and `framesPerSecond`, and the rate at
    /// which the obstacles are sampled (frame k at `k / fps` seconds).
    pub fps: f64,
    /// Width (diameter) of every particle, metres.
    pub width: f32,
    /// Whether the stage has `/Surge/Surface` (frames handed no mesh get an empty one).
    pub surface: bool,
    /// The scene's obstacles, in scene order: `/Surge/Obstacles/obstacle_N` for the N-th.
    pub obstacles: Vec<Obstacle>,
    /// The layer's `doc` string (one line saying what was exported).
    pub doc: String,
}

/// The time-sampled attributes, in the order they appear in the file (alphabetical within a prim,
/// as `usdcat` writes them).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Sampled {
    ParticleExtent,
    ParticlePoints,
    ParticleVelocities,
    ParticleWidths,
    SurfaceExtent,
    SurfaceCounts,
    SurfaceIndices,
    SurfaceNormals,
    SurfacePoints,
    /// `xformOp:translate` of the N-th obstacle.
    Translate(usize),
    /// `xformOp:orient` of the N-th obstacle.
    Orient(usize),
}

/// One attribute's samples so far, in a temporary file beside the output.
struct Part {
    what: Sampled,
    path: PathBuf,
    file: BufWriter<File>,
}

/// Writes one USDA stage from a bake's frames, streaming (see the module docs): [`Self::create`],
/// then [`Self::frame`] for each frame in order, then [`Self::finish`].
pub struct UsdWriter {
    path: PathBuf,
    settings: StageSettings,
    parts: Vec<Part>,
    /// The first and last frame written so far.
    frames: Option<(u32, u32)>,
    /// The previous sample of each moving obstacle's orientation, so that consecutive samples
    /// lie in the same hemisphere (USD interpolates between them along the shorter arc).
    last_orient: Vec<Option<DQuat>>,
    /// Scratch text of one sample, reused between frames.
    line: String,
}

/// What [`UsdWriter::finish`] wrote.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UsdSummary {
    /// The first frame (`startTimeCode`).
    pub first_frame: u32,
    /// The last frame (`endTimeCode`).
    pub last_frame: u32,
    /// Bytes of the stage file.
    pub bytes: u64,
}

impl UsdWriter {
    /// Starts the stage `path` (which must end in `.usda`; nothing is written there until
    /// [`Self::finish`]), creating the temporary files of its time samples beside it.
    pub fn create(path: &Path, settings: StageSettings) -> Result<Self, IoError> {
        let is_usda = path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case(USDA_EXTENSION));
        if !is_usda {
            return Err(usd_error(
                path,
                "only USDA text stages (.usda) are written".to_owned(),
            ));
        }
        if !(settings.fps.is_finite() && settings.fps > 0.0) {
            return Err(usd_error(
                path,
                format!("the frame rate must be positive, got {}", settings.fps),
            ));
        }
        let mut what = vec![
            Sampled::ParticleExtent,
            Sampled::ParticlePoints,
            Sampled::ParticleVelocities,
            Sampled::ParticleWidths,
        ];
        if settings.surface {
            what.extend([
                Sampled::SurfaceExtent,
                Sampled::SurfaceCounts,
                Sampled::SurfaceIndices,
                Sampled::SurfaceNormals,
                Sampled::SurfacePoints,
            ]);
        }
        for (n, o) in settings.obstacles.iter().enumerate() {
            if o.moves() {
                what.extend([Sampled::Translate(n), Sampled::Orient(n)]);
            }
        }
        let mut writer = Self {
            path: path.to_owned(),
            last_orient: vec![None; settings.obstacles.len()],
            settings,
            parts: Vec::with_capacity(what.len()),
            frames: None,
            line: String::new(),
        };
        for what in what {
            let part_path = temp_path(path);
            let file = OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&part_path)
                .map_err(|source| IoError::Write {
                    path: path.to_owned(),
                    what: "cannot create a temporary file for its time samples",
                    source,
                })?;
            writer.parts.push(Part {
                what,
                path: part_path,
                file: BufWriter::with_capacity(1 << 16, file),
            });
        }
        Ok(writer)
    }

    /// Adds frame `frame` (time code `frame`): its particle positions, their velocities (`None`:
    /// an empty sample, which USD ignores) and, for a stage with a surface, its mesh (`None`: an
    /// empty mesh). Frames must come in order without gaps.
    pub fn frame(
        &mut self,
        frame: u32,
        positions: &[Vec3],
        velocities: Option<&[Vec3]>,
        mesh: Option<&Mesh>,
    ) -> Result<(), IoError> {
        match self.frames {
            Some((_, last)) if last.checked_add(1) != Some(frame) => {
                return Err(usd_error(
                    &self.path,
                    format!("frame {frame} after frame {last}: frames must be consecutive"),
                ));
            }
            _ => {}
        }
        if let Some(v) = velocities
            && v.len() != positions.len()
        {
            return Err(IoError::LengthMismatch {
                path: self.path.clone(),
                positions: positions.len(),
                velocities: v.len(),
            });
        }
        let time = f64::from(frame) / self.settings.fps;
        let width = self.settings.width;
        let empty = Mesh::default();
        let mesh = mesh.unwrap_or(&empty);
        for i in 0..self.parts.len() {
            let mut s = std::mem::take(&mut self.line);
            s.clear();
            // Obstacles' attributes sit one level deeper (/Surge/Obstacles/obstacle_N).
            let indent = match self.parts[i].what {
                Sampled::Translate(_) | Sampled::Orient(_) => "                ",
                _ => "            ",
            };
            let _ = write!(s, "{indent}{frame}: ");
            match self.parts[i].what {
                Sampled::ParticleExtent => push_extent(&mut s, positions, 0.5 * width),
                Sampled::ParticlePoints => push_vec3s(&mut s, positions),
                Sampled::ParticleVelocities => push_vec3s(&mut s, velocities.unwrap_or(&[])),
                Sampled::ParticleWidths => {
                    s.push('[');
                    let mut w = String::new();
                    push_f32(&mut w, width);
                    for k in 0..positions.len() {
                        if k > 0 {
                            s.push_str(", ");
                        }
                        s.push_str(&w);
                    }
                    s.push(']');
                }
                Sampled::SurfaceExtent => push_extent(&mut s, &mesh.positions, 0.0),
                Sampled::SurfaceCounts => {
                    s.push('[');
                    for k in 0..mesh.triangles.len() {
                        s.push_str(if k > 0 { ", 3" } else { "3" });
                    }
                    s.push(']');
                }
                Sampled::SurfaceIndices => {
                    s.push('[');
                    for (k, i) in mesh.triangles.iter().flatten().enumerate() {
                        if k > 0 {
                            s.push_str(", ");
                        }
                        let _ = write!(s, "{i}");
                    }
                    s.push(']');
                }
                Sampled::SurfaceNormals => push_vec3s(&mut s, &mesh.normals),
                Sampled::SurfacePoints => push_vec3s(&mut s, &mesh.positions),
                Sampled::Translate(n) => {
                    let (p, _) = self.settings.obstacles[n].placement_at(time);
                    push_f64s(&mut s, &p);
                }
                Sampled::Orient(n) => {
                    let mut q = orientation_at(&self.settings.obstacles[n], time);
                    if let Some(prev) = self.last_orient[n]
                        && prev.dot(q) < 0.0
                    {
                        q = -q;
                    }
                    self.last_orient[n] = Some(q);
                    push_quat(&mut s, q);
                }
            }
            s.push_str(",\n");
            let part = &mut self.parts[i];
            let result = part.file.write_all(s.as_bytes());
            self.line = s;
            result.map_err(|source| IoError::Write {
                path: self.path.clone(),
                what: "writing its time samples to a temporary file failed",
                source,
            })?;
        }
        self.frames = Some(match self.frames {
            Some((first, _)) => (first, frame),
            None => (frame, frame),
        });
        Ok(())
    }

    /// Writes the stage: the header, then every prim with its attributes, copying each
    /// attribute's samples from its temporary file; atomically, and the temporaries are removed.
    pub fn finish(mut self) -> Result<UsdSummary, IoError> {
        let Some((first, last)) = self.frames else {
            return Err(usd_error(&self.path, "no frames to write".to_owned()));
        };
        for part in &mut self.parts {
            part.file.flush().map_err(|source| IoError::Write {
                path: self.path.clone(),
                what: "writing its time samples to a temporary file failed",
                source,
            })?;
        }
        let parts: Vec<(Sampled, PathBuf)> = self
            .parts
            .iter()
            .map(|p| (p.what, p.path.clone()))
            .collect();
        let settings = &self.settings;
        write_atomic_with(&self.path, |out| {
            write_stage(
                out,
                settings,
                first,
                last,
                &|what: Sampled, out: &mut dyn Write| {
                    let Some((_, path)) = parts.iter().find(|(w, _)| *w == what) else {
                        return Ok(());
                    };
                    std::io::copy(&mut File::open(path)?, out).map(|_| ())
                },
            )
        })?;
        let bytes = fs::metadata(&self.path).map_or(0, |m| m.len());
        Ok(UsdSummary {
            first_frame: first,
            last_frame: last,
            bytes,
        })
    }
}

impl Drop for UsdWriter {
    /// Removes the temporary files (best effort), finished or not.
    fn drop(&mut self) {
        for part in self.parts.drain(..) {
            drop(part.file);
            let _ = fs::remove_file(&part.path);
        }
    }
}

fn usd_error(path: &Path, message: String) -> IoError {
    IoError::Usd {
        path: path.to_owned(),
        message,
    }
}

/// The orientation of `obstacle` at `time` seconds: the quaternion of the rotation matrix of the
/// Euler angles that [`Obstacle::placement_at`] interpolates (the simulation's own pose).
pub fn orientation_at(obstacle: &Obstacle, time: f64) -> DQuat {
    let (_, degrees) = obstacle.placement_at(time);
    DQuat::from_mat3(&rotation_matrix(degrees)).normalize()
}

/// Copies one attribute's samples into the stream (nothing for an attribute the stage lacks).
type CopySamples<'a> = dyn Fn(Sampled, &mut dyn Write) -> std::io::Result<()> + 'a;

/// The whole stage text, with each time-sampled attribute's samples copied in by `samples`.
fn write_stage(
    out: &mut dyn Write,
    s: &StageSettings,
    first: u32,
    last: u32,
    samples: &CopySamples<'_>,
) -> std::io::Result<()> {
    let fps = s.fps;
    let sampled = |out: &mut dyn Write, decl: &str, what: Sampled| -> std::io::Result<()> {
        let indent = match what {
            Sampled::Translate(_) | Sampled::Orient(_) => "            ",
            _ => "        ",
        };
        writeln!(out, "{indent}{decl}.timeSamples = {{")?;
        samples(what, out)?;
        writeln!(out, "{indent}}}")
    };
    write!(
        out,
        "#usda 1.0\n(\n    defaultPrim = \"Surge\"\n    doc = {}\n    endTimeCode = {last}\n    \
         framesPerSecond = {fps}\n    metersPerUnit = 1\n    startTimeCode = {first}\n    \
         timeCodesPerSecond = {fps}\n    upAxis = \"Y\"\n)\n\n",
        quoted(&s.doc)
    )?;
    out.write_all(b"def Xform \"Surge\"\n{\n    def Points \"Particles\"\n    {\n")?;
    sampled(out, "float3[] extent", Sampled::ParticleExtent)?;
    sampled(out, "point3f[] points", Sampled::ParticlePoints)?;
    sampled(out, "vector3f[] velocities", Sampled::ParticleVelocities)?;
    out.write_all(
        b"        float[] widths (\n            interpolation = \"vertex\"\n        )\n",
    )?;
    sampled(out, "float[] widths", Sampled::ParticleWidths)?;
    out.write_all(b"    }\n")?;
    if s.surface {
        out.write_all(b"\n    def Mesh \"Surface\"\n    {\n")?;
        sampled(out, "float3[] extent", Sampled::SurfaceExtent)?;
        sampled(out, "int[] faceVertexCounts", Sampled::SurfaceCounts)?;
        sampled(out, "int[] faceVertexIndices", Sampled::SurfaceIndices)?;
        out.write_all(
            b"        normal3f[] normals (\n            interpolation = \"vertex\"\n        )\n",
        )?;
        sampled(out, "normal3f[] normals", Sampled::SurfaceNormals)?;
        sampled(out, "point3f[] points", Sampled::SurfacePoints)?;
        out.write_all(b"        uniform token subdivisionScheme = \"none\"\n    }\n")?;
    }
    if !s.obstacles.is_empty() {
        out.write_all(b"\n    def Xform \"Obstacles\"\n    {\n")?;
        for (n, o) in s.obstacles.iter().enumerate() {
            if n > 0 {
                out.write_all(b"\n")?;
            }
            write_obstacle(out, n, o, f64::from(first) / fps, &sampled)?;
        }
        out.write_all(b"    }\n")?;
    }
    out.write_all(b"}\n")
}

/// Writes what an attribute's samples are copied into (see [`write_stage`]).
type Sampler<'a> = dyn Fn(&mut dyn Write, &str, Sampled) -> std::io::Result<()> + 'a;

/// One obstacle prim: its geometry, then its transform (time-sampled when it moves, else the pose
/// at `time`, the first frame's).
fn write_obstacle(
    out: &mut dyn Write,
    n: usize,
    o: &Obstacle,
    time: f64,
    sampled: &Sampler<'_>,
) -> std::io::Result<()> {
    let mut s = String::new();
    let (kind, scale) = match &o.shape {
        ObstacleShape::Box { size } => ("Cube", Some(*size)),
        ObstacleShape::Sphere { .. } => ("Sphere", None),
        ObstacleShape::Cylinder { .. } => ("Cylinder", None),
        ObstacleShape::Mesh(_) => ("Mesh", None),
    };
    let _ = writeln!(s, "        def {kind} \"obstacle_{n}\"\n        {{");
    let extent = |s: &mut String, half: [f64; 3]| {
        s.push_str("            float3[] extent = ");
        push_f64_pairs(s, [half.map(|h| -h), half]);
        s.push('\n');
    };
    match &o.shape {
        ObstacleShape::Box { .. } => {
            extent(&mut s, [0.5; 3]);
            s.push_str("            double size = 1\n");
        }
        ObstacleShape::Sphere { radius } => {
            extent(&mut s, [*radius; 3]);
            let _ = writeln!(s, "            double radius = {radius:?}");
        }
        ObstacleShape::Cylinder {
            radius,
            height,
            axis,
        } => {
            let mut half = [*radius; 3];
            half[axis.index()] = 0.5 * height;
            extent(&mut s, half);
            let axis = match axis {
                Axis::X => "X",
                Axis::Y => "Y",
                Axis::Z => "Z",
            };
            let _ = writeln!(s, "            uniform token axis = \"{axis}\"");
            let _ = writeln!(s, "            double height = {height:?}");
            let _ = writeln!(s, "            double radius = {radius:?}");
        }
        ObstacleShape::Mesh(m) => {
            let (points, indices) = welded(&m.triangles, m.scale);
            s.push_str("            float3[] extent = ");
            push_extent(&mut s, &points, 0.0);
            s.push_str("\n            int[] faceVertexCounts = [");
            for k in 0..indices.len() / 3 {
                s.push_str(if k > 0 { ", 3" } else { "3" });
            }
            s.push_str("]\n            int[] faceVertexIndices = [");
            for (k, i) in indices.iter().enumerate() {
                let _ = write!(s, "{}{i}", if k > 0 { ", " } else { "" });
            }
            s.push_str("]\n            point3f[] points = ");
            push_vec3s(&mut s, &points);
            s.push_str("\n            uniform token subdivisionScheme = \"none\"\n");
        }
    }
    out.write_all(s.as_bytes())?;
    s.clear();
    if o.moves() {
        sampled(out, "double3 xformOp:translate", Sampled::Translate(n))?;
        sampled(out, "quatf xformOp:orient", Sampled::Orient(n))?;
    } else {
        let (p, _) = o.placement_at(time);
        s.push_str("            double3 xformOp:translate = ");
        push_f64s(&mut s, &p);
        s.push_str("\n            quatf xformOp:orient = ");
        push_quat(&mut s, orientation_at(o, time));
        s.push('\n');
    }
    let mut order = String::from("\"xformOp:translate\", \"xformOp:orient\"");
    if let Some(size) = scale {
        s.push_str("            float3 xformOp:scale = ");
        push_f64s(&mut s, &size);
        s.push('\n');
        order.push_str(", \"xformOp:scale\"");
    }
    let _ = writeln!(
        s,
        "            uniform token[] xformOpOrder = [{order}]\n        }}"
    );
    out.write_all(s.as_bytes())
}

/// The distinct vertices of a triangle list (file coordinates times `scale`) and the triangles'
/// indices into them.
fn welded(triangles: &[[[f64; 3]; 3]], scale: f64) -> (Vec<Vec3>, Vec<u32>) {
    let mut index = std::collections::HashMap::new();
    let mut points = Vec::new();
    let mut indices = Vec::with_capacity(3 * triangles.len());
    for v in triangles.iter().flatten() {
        let p = Vec3::new(
            (v[0] * scale) as f32,
            (v[1] * scale) as f32,
            (v[2] * scale) as f32,
        );
        let i = *index
            .entry(p.to_array().map(f32::to_bits))
            .or_insert_with(|| {
                points.push(p);
                (points.len() - 1) as u32
            });
        indices.push(i);
    }
    (points, indices)
}

/// A USDA string literal.
fn quoted(text: &str) -> String {
    let mut s = String::with_capacity(text.len() + 2);
    s.push('"');
    for c in text.chars() {
        match c {
            '"' => s.push_str("\\\""),
            '\\' => s.push_str("\\\\"),
            '\n' => s.push_str("\\n"),
            c if c.is_control() => s.push(' '),
            c => s.push(c),
        }
    }
    s.push('"');
    s
}

/// `v`, shortest round-trip (`{:?}` switches to exponent notation for very large and small
/// magnitudes, which USDA reads as floats; `{}` would spell 1e20 as an integer literal).
fn push_f32(s: &mut String, v: f32) {
    if v.is_nan() {
        s.push_str("nan");
    } else {
        let _ = write!(s, "{v:?}");
    }
}

fn push_f64(s: &mut String, v: f64) {
    if v.is_nan() {
        s.push_str("nan");
    } else {
        let _ = write!(s, "{v:?}");
    }
}

/// `(x, y, z)`.
fn push_f64s(s: &mut String, v: &[f64; 3]) {
    s.push('(');
    for (k, &x) in v.iter().enumerate() {
        if k > 0 {
            s.push_str(", ");
        }
        push_f64(s, x);
    }
    s.push(')');
}

/// `[(x, y, z), (x, y, z)]`.
fn push_f64_pairs(s: &mut String, v: [[f64; 3]; 2]) {
    s.push('[');
    push_f64s(s, &v[0]);
    s.push_str(", ");
    push_f64s(s, &v[1]);
    s.push(']');
}

/// `[(x, y, z), …]`.
fn push_vec3s(s: &mut String, v: &[Vec3]) {
    s.reserve(v.len() * 36);
    s.push('[');
    for (k, p) in v.iter().enumerate() {
        s.push_str(if k > 0 { ", (" } else { "(" });
        push_f32(s, p.x);
        s.push_str(", ");
        push_f32(s, p.y);
        s.push_str(", ");
        push_f32(s, p.z);
        s.push(')');
    }
    s.push(']');
}

/// A quatf, `(w, x, y, z)` as USDA orders it.
fn push_quat(s: &mut String, q: DQuat) {
    s.push('(');
    for (k, v) in [q.w, q.x, q.y, q.z].into_iter().enumerate() {
        if k > 0 {
            s.push_str(", ");
        }
        push_f32(s, v as f32);
    }
    s.push(')');
}

/// The bounding box of the finite points of `v`, grown by `pad`: `[(min), (max)]` (all zeros for
/// no points).
fn push_extent(s: &mut String, v: &[Vec3], pad: f32) {
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for p in v.iter().filter(|p| p.is_finite()) {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    if lo.x > hi.x {
        (lo, hi) = (Vec3::ZERO, Vec3::ZERO);
    } else {
        lo -= Vec3::splat(pad);
        hi += Vec3::splat(pad);
    }
    push_vec3s(s, &[lo, hi]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_dir::TestDir;
    use surge_core::Keyframe;

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(dir)
            .expect("list")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    fn keyframe(time: f64, position: [f64; 3], rotation: [f64; 3]) -> Keyframe {
        Keyframe {
            time,
            position,
            rotation,
        }
    }

    /// A static box turned by no angle and a sphere that slides 1 m along x in 1 s (2 fps: frame
    /// 1 is halfway), so every number in the text is exact on any platform.
    fn obstacles() -> Vec<Obstacle> {
        vec![
            Obstacle {
                shape: ObstacleShape::Box {
                    size: [0.5, 0.25, 2.0],
                },
                center: [1.0, 0.125, 0.5],
                rotation: [0.0; 3],
                keyframes: Vec::new(),
            },
            Obstacle {
                shape: ObstacleShape::Sphere { radius: 0.25 },
                center: [0.0; 3],
                rotation: [0.0; 3],
                keyframes: vec![
                    keyframe(0.0, [0.0, 0.5, 0.0], [0.0; 3]),
                    keyframe(1.0, [1.0, 0.5, 0.0], [0.0; 3]),
                ],
            },
        ]
    }

    const EXPECTED: &str = r#"#usda 1.0
(
    defaultPrim = "Surge"
    doc = "test \"bake\""
    endTimeCode = 1
    framesPerSecond = 2
    metersPerUnit = 1
    startTimeCode = 0
    timeCodesPerSecond = 2
    upAxis = "Y"
)

def Xform "Surge"
{
    def Points "Particles"
    {
        float3[] extent.timeSamples = {
            0: [(-0.05, 0.95, 2.95), (0.35000002, 1.05, 3.05)],
            1: [(0.45, -0.05, -0.05), (0.55, 0.05, 0.05)],
        }
        point3f[] points.timeSamples = {
            0: [(0.0, 1.0, 3.0), (0.3, 1.0, 3.0)],
            1: [(0.5, 0.0, 0.0)],
        }
        vector3f[] velocities.timeSamples = {
            0: [(1.0, 0.0, 0.0), (0.0, -2.5, 1e-20)],
            1: [],
        }
        float[] widths (
            interpolation = "vertex"
        )
        float[] widths.timeSamples = {
            0: [0.1, 0.1],
            1: [0.1],
        }
    }

    def Mesh "Surface"
    {
        float3[] extent.timeSamples = {
            0: [(0.0, 0.0, 0.0), (1.0, 1.0, 0.0)],
            1: [(0.0, 0.0, 0.0), (0.0, 0.0, 0.0)],
        }
        int[] faceVertexCounts.timeSamples = {
            0: [3],
            1: [],
        }
        int[] faceVertexIndices.timeSamples = {
            0: [0, 1, 2],
            1: [],
        }
        normal3f[] normals (
            interpolation = "vertex"
        )
        normal3f[] normals.timeSamples = {
            0: [(0.0, 0.0, 1.0), (0.0, 0.0, 1.0), (0.0, 0.0, 1.0)],
            1: [],
        }
        point3f[] points.timeSamples = {
            0: [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)],
            1: [],
        }
        uniform token subdivisionScheme = "none"
    }

    def Xform "Obstacles"
    {
        def Cube "obstacle_0"
        {
            float3[] extent = [(-0.5, -0.5, -0.5), (0.5, 0.5, 0.5)]
            double size = 1
            double3 xformOp:translate = (1.0, 0.125, 0.5)
            quatf xformOp:orient = (1.0, 0.0, 0.0, 0.0)
            float3 xformOp:scale = (0.5, 0.25, 2.0)
            uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:orient", "xformOp:scale"]
        }

        def Sphere "obstacle_1"
        {
            float3[] extent = [(-0.25, -0.25, -0.25), (0.25, 0.25, 0.25)]
            double radius = 0.25
            double3 xformOp:translate.timeSamples = {
                0: (0.0, 0.5, 0.0),
                1: (0.5, 0.5, 0.0),
            }
            quatf xformOp:orient.timeSamples = {
                0: (1.0, 0.0, 0.0, 0.0),
                1: (1.0, 0.0, 0.0, 0.0),
            }
            uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:orient"]
        }
    }
}
"#;

    /// The exact text of a two-frame stage: metadata, every prim, every sample in frame order,
    /// and nothing left beside it.
    #[test]
    fn writes_the_exact_stage() {
        let dir = TestDir::new("usd-exact");
        let path = dir.path().join("bake.usda");
        let settings = StageSettings {
            fps: 2.0,
            width: 0.1,
            surface: true,
            obstacles: obstacles(),
            doc: "test \"bake\"".into(),
        };
        let mut w = UsdWriter::create(&path, settings).expect("create");
        let mesh = Mesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y],
            normals: vec![Vec3::Z; 3],
            triangles: vec![[0, 1, 2]],
        };
        let p0 = [Vec3::new(0.0, 1.0, 3.0), Vec3::new(0.3, 1.0, 3.0)];
        let v0 = [Vec3::X, Vec3::new(0.0, -2.5, 1e-20)];
        w.frame(0, &p0, Some(&v0), Some(&mesh)).expect("frame 0");
        w.frame(1, &[Vec3::new(0.5, 0.0, 0.0)], None, None)
            .expect("frame 1");
        let summary = w.finish().expect("finish");
        let text = fs::read_to_string(&path).expect("read");
        assert_eq!(text, EXPECTED, "\n{text}");
        assert_eq!(
            summary,
            UsdSummary {
                first_frame: 0,
                last_frame: 1,
                bytes: EXPECTED.len() as u64
            }
        );
        assert_eq!(names(dir.path()), ["bake.usda"]);
    }

    /// Every f32 is written so that it parses back to the same bits.
    #[test]
    fn floats_round_trip() {
        let values = [
            0.1f32,
            1.0 / 3.0,
            -7.654321e-12,
            3.4028235e38,
            f32::MIN_POSITIVE,
            1e-45,
            123456.79,
            -0.0,
        ];
        for v in values {
            let mut s = String::new();
            push_f32(&mut s, v);
            let back: f32 = s.parse().expect("parses");
            assert_eq!(back.to_bits(), v.to_bits(), "{v} written as {s}");
            // Large and tiny magnitudes in exponent notation, never as long integer literals.
            assert!(s.len() <= 16, "{v} written as {s}");
        }
        let mut s = String::new();
        push_vec3s(
            &mut s,
            &[Vec3::new(f32::NAN, f32::INFINITY, f32::NEG_INFINITY)],
        );
        assert_eq!(s, "[(nan, inf, -inf)]");
    }

    /// The orientation samples are the simulation's rotation (`Rz·Ry·Rx` of the interpolated Euler
    /// angles) as a unit quaternion, and consecutive samples of a spinning obstacle stay in one
    /// hemisphere, so that USD's interpolation between them takes the short way.
    #[test]
    fn orientations_follow_the_keyframes_without_flips() {
        let spinning = Obstacle {
            shape: ObstacleShape::Cylinder {
                radius: 0.1,
                height: 0.5,
                axis: Axis::Y,
            },
            center: [0.0; 3],
            rotation: [0.0; 3],
            keyframes: vec![
                keyframe(0.0, [0.5, 0.5, 0.5], [0.0, 0.0, 0.0]),
                keyframe(1.0, [0.5, 0.5, 0.5], [30.0, 720.0, 0.0]),
            ],
        };
        for t in [0.0, 0.25, 0.3, 0.9, 2.0] {
            let q = orientation_at(&spinning, t);
            let m = rotation_matrix(spinning.placement_at(t).1);
            for v in [glam::DVec3::X, glam::DVec3::Y, glam::DVec3::Z] {
                assert!((q * v - m * v).length() < 1e-12, "t {t}");
            }
        }
        let dir = TestDir::new("usd-spin");
        let path = dir.path().join("spin.usda");
        let settings = StageSettings {
            fps: 24.0,
            width: 0.01,
            surface: false,
            obstacles: vec![spinning],
            doc: String::new(),
        };
        let mut w = UsdWriter::create(&path, settings).expect("create");
        for f in 0..=24 {
            w.frame(f, &[], None, None).expect("frame");
        }
        w.finish().expect("finish");
        let text = fs::read_to_string(&path).expect("read");
        let orient = text
            .split("quatf xformOp:orient.timeSamples = {")
            .nth(1)
            .and_then(|s| s.split('}').next())
            .expect("orient samples");
        let quats: Vec<[f64; 4]> = orient
            .lines()
            .filter_map(|l| l.split_once(": ("))
            .map(|(_, q)| {
                let v: Vec<f64> = q
                    .trim_end_matches("),")
                    .split(", ")
                    .map(|x| x.parse().expect("number"))
                    .collect();
                [v[0], v[1], v[2], v[3]]
            })
            .collect();
        assert_eq!(quats.len(), 25);
        for pair in quats.windows(2) {
            let dot: f64 = (0..4).map(|i| pair[0][i] * pair[1][i]).sum();
            assert!(dot > 0.0, "{pair:?}");
        }
        assert!(text.contains("uniform token axis = \"Y\""), "{text}");
        assert!(!text.contains("def Mesh \"Surface\""), "{text}");
    }

    /// A mesh obstacle becomes a static Mesh prim of its welded, scaled triangles.
    #[test]
    fn mesh_obstacles_are_welded_and_scaled() {
        let tri = |a: [f64; 3], b: [f64; 3], c: [f64; 3]| [a, b, c];
        let (o, x, y, z) = ([0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]);
        let triangles = vec![tri(o, y, x), tri(o, x, z), tri(o, z, y), tri(x, y, z)];
        let (points, indices) = welded(&triangles, 2.0);
        assert_eq!(points.len(), 4);
        assert_eq!(indices.len(), 12);
        assert_eq!(points[1], Vec3::new(0.0, 2.0, 0.0));
        assert_eq!(&indices[..6], &[0, 1, 2, 0, 2, 3]);
    }

    /// A stage that is not `.usda`, frames out of order and a stage without frames are refused,
    /// naming the file, and a writer dropped unfinished leaves nothing behind.
    #[test]
    fn refuses_bad_use_and_cleans_up() {
        let dir = TestDir::new("usd-bad");
        let settings = || StageSettings {
            fps: 30.0,
            width: 0.01,
            surface: true,
            obstacles: obstacles(),
            doc: String::new(),
        };
        for name in ["a.usdc", "a.usd", "a.usdz", "a"] {
            let e = UsdWriter::create(&dir.path().join(name), settings())
                .err()
                .expect("refused");
            assert!(
                e.to_string().contains(name) && e.to_string().contains(".usda"),
                "{e}"
            );
        }
        let path = dir.path().join("b.usda");
        let mut w = UsdWriter::create(&path, settings()).expect("create");
        w.frame(3, &[Vec3::ZERO], None, None).expect("frame 3");
        let e = w.frame(5, &[Vec3::ZERO], None, None).expect_err("gap");
        assert!(e.to_string().contains("frame 5 after frame 3"), "{e}");
        let e = w
            .frame(4, &[Vec3::ZERO], Some(&[]), None)
            .expect_err("velocities");
        assert!(
            e.to_string().contains("1 positions but 0 velocities"),
            "{e}"
        );
        assert!(
            names(dir.path()).len() > 1,
            "the temporaries exist meanwhile"
        );
        drop(w);
        assert!(names(dir.path()).is_empty(), "{:?}", names(dir.path()));
        let w = UsdWriter::create(&path, settings()).expect("create");
        let e = w.finish().expect_err("no frames");
        assert!(e.to_string().contains("no frames"), "{e}");
        assert!(names(dir.path()).is_empty(), "{:?}", names(dir.path()));
    }
}
