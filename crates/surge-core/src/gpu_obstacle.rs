//! Plain-data obstacle records shared with `shaders/solid.wgsl` (obstacles on the GPU): one
//! [`GpuObstacle`] per analytic obstacle and substep, with both poses of the substep and its rigid
//! motion, formed on the host exactly as [`crate::obstacle::SolidState`] forms them, so the
//! shader's f32 arithmetic reads the same operands as the CPU backend's.
//!
//! A mesh's sampled field ([`crate::mesh_sdf::MeshSdf`]) goes into one shared value buffer
//! ([`gpu_mesh_values`]); its record holds the lattice and the offset of its values there.

use bytemuck::{Pod, Zeroable};

use crate::obstacle::{ObstacleSet, Pose, ShapeSdf};

/// [`GpuObstacle::kind`] of a box.
pub const SHAPE_BOX: u32 = 0;
/// A sphere.
pub const SHAPE_SPHERE: u32 = 1;
/// A cylinder.
pub const SHAPE_CYLINDER: u32 = 2;
/// A mesh's sampled distance field.
pub const SHAPE_MESH: u32 = 3;

/// One obstacle during one substep (`Obstacle` in WGSL). Matrices are stored as their columns
/// (xyz of a `vec4`, w unused); `to_local(x) = rot1ᵀ·(x − trans1)` as in [`Pose::to_local`].
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuObstacle {
    /// `[kind, cylinder axis, moving (0/1), 0]`: `SHAPE_*`, the axis 0..3, and whether the
    /// obstacle moves during the substep (`motion_*` are then its velocity field).
    pub kind: [u32; 4],
    /// Box: half extents xyz; sphere: radius in x; cylinder: radius in x, half height in y;
    /// mesh: the local position of lattice node 0 in xyz and the node spacing in w. Metres.
    pub shape: [f32; 4],
    /// Mesh: nodes along x, y, z, and the offset of its values in [`gpu_mesh_values`]; else 0.
    pub lattice: [u32; 4],
    /// Columns of the rotation's transpose at the substep's end (world to local).
    pub inv_rot1: [[f32; 4]; 3],
    /// Rotation at the substep's end (local to world), columns.
    pub rot1: [[f32; 4]; 3],
    /// World position of the local origin at the substep's end, metres.
    pub trans1: [f32; 4],
    /// Columns of the rotation's transpose at the substep's start.
    pub inv_rot0: [[f32; 4]; 3],
    /// World position of the local origin at the substep's start, metres.
    pub trans0: [f32; 4],
    /// Columns of `A` of the rigid velocity `v(x) = A·(x − trans1) + b`, 1/s.
    pub motion_a: [[f32; 4]; 3],
    /// `b`, m/s.
    pub motion_b: [f32; 4],
}

fn columns(m: glam::Mat3) -> [[f32; 4]; 3] {
    [m.x_axis, m.y_axis, m.z_axis].map(|c| [c.x, c.y, c.z, 0.0])
}

fn vec4(v: glam::Vec3) -> [f32; 4] {
    [v.x, v.y, v.z, 0.0]
}

/// Every mesh obstacle's sampled φ, in scene order, concatenated (the records' `lattice[3]`
/// offsets point into it); a single 0 when there is no mesh (a buffer is never empty).
pub fn gpu_mesh_values(set: &ObstacleSet) -> Vec<f32> {
    let mut values = Vec::new();
    for shape in &set.shapes {
        if let ShapeSdf::Mesh(m) = shape {
            values.extend_from_slice(&m.values);
        }
    }
    if values.is_empty() {
        values.push(0.0);
    }
    values
}

/// The records of `set` for the substep `[t0, t1]`, in scene order (`None` is not returned for
/// any shape of today; kept for shapes without a record).
pub fn gpu_obstacles(set: &ObstacleSet, t0: f64, t1: f64) -> Option<Vec<GpuObstacle>> {
    let st = set.state(t0, t1);
    let mut offset = 0u32;
    st.shapes
        .iter()
        .enumerate()
        .map(|(o, shape)| {
            let mut lattice = [0u32; 4];
            let (kind, params) = match shape {
                ShapeSdf::Box { half } => ([SHAPE_BOX, 0], [half.x, half.y, half.z, 0.0]),
                ShapeSdf::Sphere { radius } => ([SHAPE_SPHERE, 0], [*radius, 0.0, 0.0, 0.0]),
                ShapeSdf::Cylinder {
                    radius,
                    half_height,
                    axis,
                } => (
                    [SHAPE_CYLINDER, *axis as u32],
                    [*radius, *half_height, 0.0, 0.0],
                ),
                ShapeSdf::Mesh(m) => {
                    let d = m.dims.map(|n| n as u32);
                    lattice = [d[0], d[1], d[2], offset];
                    offset += u32::try_from(m.values.len()).ok()?;
                    ([SHAPE_MESH, 0], [m.origin.x, m.origin.y, m.origin.z, m.h])
                }
            };
            let (p0, p1): (&Pose, &Pose) = (&st.poses0[o], &st.poses1[o]);
            let (a, b, moving) = match st.motion[o] {
                Some((a, b)) => (a, b, 1),
                None => (glam::Mat3::ZERO, glam::Vec3::ZERO, 0),
            };
            Some(GpuObstacle {
                kind: [kind[0], kind[1], moving, 0],
                shape: params,
                lattice,
                inv_rot1: columns(p1.rotation.transpose()),
                rot1: columns(p1.rotation),
                trans1: vec4(p1.translation),
                inv_rot0: columns(p0.rotation.transpose()),
                trans0: vec4(p0.translation),
                motion_a: columns(a),
                motion_b: vec4(b),
            })
        })
        .collect()
}

/// The uniform block of the solid passes (`SolidInfo` in WGSL).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuSolidInfo {
    /// Obstacles in the record buffer.
    pub count: u32,
    /// 1 when any obstacle moves during the substep (faces then carry solid velocities).
    pub moving: u32,
    /// Open fractions below this are closed (`surge_cpu::solid::MIN_OPEN`).
    pub min_open: f32,
    /// Clearance of the particle constraint, cells (`surge_cpu::solid::PUSH_MARGIN`).
    pub margin: f32,
}
