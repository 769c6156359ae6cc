//! Solid obstacles: the scene model of `[[obstacle]]` tables, their keyframed rigid
//! motion, and the geometry both backends evaluate — signed distance φ (< 0 inside, metres), rigid
//! solid velocity, and the open fraction of a grid face.
//!
//! # Frames and motion
//! Every shape is defined in its own *local frame*, centred on the origin. The pose at time t maps
//! local to world coordinates, `x = R·l + c`, where `c` is the obstacle's position (`center`, or the
//! keyframes' `position`) and `R` the rotation of its Euler angles in degrees `[a, b, c]`:
//! `R = Rz(c)·Ry(b)·Rx(a)` — about x first, then y, then z, all about the fixed world axes.
//! Between two keyframes the position and the three angles are interpolated linearly (not slerp:
//! simple, exact for rotation about one axis, and what an animator's Euler curves do); before the
//! first keyframe and after the last the pose is held.
//!
//! # Solid velocity over a substep
//! A substep runs from `t0` to `t1` and all grid passes see the solid at `t1`. The solid velocity at
//! `x` is the mean velocity over the substep of the material point that is at `x` at `t1`:
//! `v(x) = ((x − c1) − R0·R1ᵀ·(x − c1) + (c1 − c0)) / (t1 − t0)` ([`SolidState::velocity_of`]),
//! so a particle carried at that velocity ends exactly where the solid carried it. The matrix and
//! offset are formed in f64 once per substep, so `v` has no cancellation error in f32.
//!
//! Every formula here is f32 and branch-light, so it can be written the same way in WGSL.

use std::path::PathBuf;
use std::sync::Arc;

use glam::{DMat3, DVec3, Mat3, Vec3};

use crate::mesh_sdf::MeshSdf;

/// Open fractions below this are closed (Δx² units): keeps the pressure rows well conditioned.
/// Both backends' solid passes use it.
pub const MIN_OPEN: f32 = 0.01;
/// Clearance, in cells, that the particle constraint leaves between a particle and a solid (and
/// that seeding leaves, [`crate::seed::seed_clear`]).
pub const PUSH_MARGIN: f32 = 0.01;
/// Most passes of the classification that fills empty cut cells next to the liquid.
pub const LIQUID_FILL_PASSES: usize = 4;

/// The side of a cell that lies above it for the liquid fill of the obstacles' classification:
/// the axis `gravity` (m/s², in f32 as the GPU holds it) leans along most (the first of equals)
/// and whether the side against gravity is that axis's + side; `None` without gravity.
pub fn fill_up(gravity: [f32; 3]) -> Option<(usize, bool)> {
    let mut axis = 0;
    for a in 1..3 {
        if gravity[a].abs() > gravity[axis].abs() {
            axis = a;
        }
    }
    (gravity[axis] != 0.0).then_some((axis, gravity[axis] < 0.0))
}

/// The axis of a cylinder.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Axis {
    /// Along x.
    X,
    /// Along y (up).
    #[default]
    Y,
    /// Along z.
    Z,
}

impl Axis {
    /// 0, 1 or 2.
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }
}

/// A triangle mesh read from an OBJ file, in the file's own coordinates (before `scale`).
#[derive(Clone, Debug, PartialEq)]
pub struct MeshShape {
    /// The OBJ file, as resolved against the scene file's directory.
    pub file: PathBuf,
    /// Uniform scale applied to the file's coordinates, > 0.
    pub scale: f64,
    /// The triangles, three vertices each, file coordinates.
    pub triangles: Arc<Vec<[[f64; 3]; 3]>>,
}

/// The geometry of an obstacle, in its local frame (centred on the origin).
#[derive(Clone, Debug, PartialEq)]
pub enum ObstacleShape {
    /// An axis-aligned (in the local frame) box of edge lengths `size`, metres.
    Box {
        /// Edge lengths, metres.
        size: [f64; 3],
    },
    /// A sphere.
    Sphere {
        /// Radius, metres.
        radius: f64,
    },
    /// A solid circular cylinder with flat caps.
    Cylinder {
        /// Radius, metres.
        radius: f64,
        /// Length along `axis`, metres.
        height: f64,
        /// The axis, in the local frame.
        axis: Axis,
    },
    /// A closed triangle mesh, turned into a signed distance field at cell resolution.
    Mesh(MeshShape),
}

impl ObstacleShape {
    /// The shape's name in the scene file.
    pub fn name(&self) -> &'static str {
        match self {
            ObstacleShape::Box { .. } => "box",
            ObstacleShape::Sphere { .. } => "sphere",
            ObstacleShape::Cylinder { .. } => "cylinder",
            ObstacleShape::Mesh(_) => "mesh",
        }
    }
}

/// One keyframe of an obstacle's motion.
#[derive(Clone, Debug, PartialEq)]
pub struct Keyframe {
    /// Time, seconds; strictly increasing along the list.
    pub time: f64,
    /// Where the local origin is, world metres.
    pub position: [f64; 3],
    /// Euler angles about x, y, z, degrees (applied x first, see the module docs).
    pub rotation: [f64; 3],
}

/// A solid obstacle inside the domain: a shape, a placement and an optional keyframed motion.
#[derive(Clone, Debug, PartialEq)]
pub struct Obstacle {
    /// The geometry.
    pub shape: ObstacleShape,
    /// Position of the local origin when there are no keyframes, world metres.
    pub center: [f64; 3],
    /// Euler angles of the placement when there are no keyframes, degrees.
    pub rotation: [f64; 3],
    /// Keyframes of the motion (empty: static).
    pub keyframes: Vec<Keyframe>,
}

/// Rotation matrix of Euler angles in degrees, `Rz(c)·Ry(b)·Rx(a)`, f64.
pub fn rotation_matrix(degrees: [f64; 3]) -> DMat3 {
    let [a, b, c] = degrees.map(f64::to_radians);
    DMat3::from_rotation_z(c) * DMat3::from_rotation_y(b) * DMat3::from_rotation_x(a)
}

/// A rigid placement: world = `rotation`·local + `translation`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Local to world rotation.
    pub rotation: Mat3,
    /// World position of the local origin, metres.
    pub translation: Vec3,
}

impl Pose {
    /// Local coordinates of world point `x`.
    #[inline]
    pub fn to_local(&self, x: Vec3) -> Vec3 {
        self.rotation.transpose() * (x - self.translation)
    }

    /// World coordinates of local point `l`.
    #[inline]
    pub fn to_world(&self, l: Vec3) -> Vec3 {
        self.rotation * l + self.translation
    }
}

impl Obstacle {
    /// Position and Euler angles (degrees) at time `t`, f64 (see the module docs).
    pub fn placement_at(&self, t: f64) -> ([f64; 3], [f64; 3]) {
        let k = &self.keyframes;
        let (Some(first), Some(last)) = (k.first(), k.last()) else {
            return (self.center, self.rotation);
        };
        if t <= first.time {
            return (first.position, first.rotation);
        }
        if t >= last.time {
            return (last.position, last.rotation);
        }
        // The segment holding t: the first keyframe after t and the one before it.
        let n = k
            .iter()
            .position(|f| f.time > t)
            .unwrap_or(k.len() - 1)
            .max(1);
        let (a, b) = (&k[n - 1], &k[n]);
        let s = (t - a.time) / (b.time - a.time);
        let lerp = |x: [f64; 3], y: [f64; 3]| std::array::from_fn(|i| x[i] + s * (y[i] - x[i]));
        (lerp(a.position, b.position), lerp(a.rotation, b.rotation))
    }

    /// The pose at time `t`.
    pub fn pose_at(&self, t: f64) -> Pose {
        let (p, r) = self.placement_at(t);
        Pose {
            rotation: rotation_matrix(r).as_mat3(),
            translation: DVec3::from(p).as_vec3(),
        }
    }

    /// Whether the obstacle ever moves (two keyframes with different placements).
    pub fn moves(&self) -> bool {
        self.keyframes
            .windows(2)
            .any(|w| w[0].position != w[1].position || w[0].rotation != w[1].rotation)
    }

    /// An upper bound of the speed of any point of the solid during `[t0, t1]`, m/s: over the
    /// keyframe segments that overlap the interval, `|Δposition|/Δt + (Σ|Δangle|)/Δt · radius`,
    /// where `radius` bounds the distance of the solid's points from its local origin (the angular
    /// speed of Euler angles changing at constant rates is at most the sum of the rates).
    pub fn max_speed(&self, t0: f64, t1: f64, radius: f64) -> f64 {
        self.keyframes
            .windows(2)
            .filter(|w| w[1].time > t0 && w[0].time < t1)
            .map(|w| {
                let dt = w[1].time - w[0].time;
                let dp: f64 = (0..3)
                    .map(|i| (w[1].position[i] - w[0].position[i]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                let da: f64 = (0..3)
                    .map(|i| (w[1].rotation[i] - w[0].rotation[i]).abs().to_radians())
                    .sum();
                (dp + da * radius) / dt
            })
            .fold(0.0, f64::max)
    }
}

/// The evaluable signed distance of one shape, local frame, metres.
#[derive(Clone, Debug)]
pub enum ShapeSdf {
    /// Box of half extents `half`.
    Box {
        /// Half the edge lengths.
        half: Vec3,
    },
    /// Sphere.
    Sphere {
        /// Radius.
        radius: f32,
    },
    /// Cylinder along `axis`.
    Cylinder {
        /// Radius.
        radius: f32,
        /// Half the length along the axis.
        half_height: f32,
        /// 0, 1 or 2.
        axis: usize,
    },
    /// Sampled field of a mesh.
    Mesh(Arc<MeshSdf>),
}

impl ShapeSdf {
    /// The field of `shape`; meshes are sampled with node spacing `h` metres.
    pub fn new(shape: &ObstacleShape, h: f64) -> Self {
        match shape {
            ObstacleShape::Box { size } => ShapeSdf::Box {
                half: (DVec3::from(*size) * 0.5).as_vec3(),
            },
            ObstacleShape::Sphere { radius } => ShapeSdf::Sphere {
                radius: *radius as f32,
            },
            ObstacleShape::Cylinder {
                radius,
                height,
                axis,
            } => ShapeSdf::Cylinder {
                radius: *radius as f32,
                half_height: (*height * 0.5) as f32,
                axis: axis.index(),
            },
            ObstacleShape::Mesh(m) => {
                ShapeSdf::Mesh(Arc::new(MeshSdf::build(&m.triangles, m.scale, h)))
            }
        }
    }

    /// Signed distance at local point `l`, metres, < 0 inside. Exact for the analytic shapes
    /// (Euclidean distance outside, minus the distance to the surface inside); trilinear in the
    /// sampled field for meshes.
    #[inline]
    pub fn eval(&self, l: Vec3) -> f32 {
        match self {
            ShapeSdf::Box { half } => {
                let q = l.abs() - *half;
                q.max(Vec3::ZERO).length() + q.max_element().min(0.0)
            }
            ShapeSdf::Sphere { radius } => l.length() - radius,
            ShapeSdf::Cylinder {
                radius,
                half_height,
                axis,
            } => {
                let a = l[*axis];
                let radial = (l.length_squared() - a * a).max(0.0).sqrt() - radius;
                let along = a.abs() - half_height;
                let (x, y) = (radial.max(0.0), along.max(0.0));
                (x * x + y * y).sqrt() + radial.max(along).min(0.0)
            }
            ShapeSdf::Mesh(m) => m.eval(l),
        }
    }

    /// Largest distance of a point of the solid from the local origin, metres.
    pub fn bounding_radius(&self) -> f32 {
        match self {
            ShapeSdf::Box { half } => half.length(),
            ShapeSdf::Sphere { radius } => *radius,
            ShapeSdf::Cylinder {
                radius,
                half_height,
                ..
            } => (radius * radius + half_height * half_height).sqrt(),
            ShapeSdf::Mesh(m) => m.bounding_radius,
        }
    }
}

/// The obstacles of a scene, ready to evaluate: each with its distance field.
#[derive(Clone, Debug, Default)]
pub struct ObstacleSet {
    /// The scene's obstacles, in scene order.
    pub obstacles: Vec<Obstacle>,
    /// Their fields, same order.
    pub shapes: Vec<ShapeSdf>,
}

impl ObstacleSet {
    /// Prepares `obstacles` for a grid of cell size `dx` metres (meshes are sampled at `dx`).
    pub fn new(obstacles: &[Obstacle], dx: f64) -> Self {
        Self {
            obstacles: obstacles.to_vec(),
            shapes: obstacles
                .iter()
                .map(|o| ShapeSdf::new(&o.shape, dx))
                .collect(),
        }
    }

    /// Whether there are no obstacles.
    pub fn is_empty(&self) -> bool {
        self.obstacles.is_empty()
    }

    /// Moves obstacle `index` from where it is at `time` (s) to `position` (world metres) and
    /// `rotation` (Euler angles, degrees) by `time + duration`, and keeps it there: its keyframes
    /// become these two, so the solid's velocity over `[time, time + duration]` is that of the
    /// motion, exactly as for keyframes written in the scene (the keyframes it had after `time`
    /// are dropped). For control from code between frames (`duration`: one frame). `None` when
    /// there is no such obstacle or `duration` is not positive and finite.
    pub fn move_to(
        &mut self,
        index: usize,
        time: f64,
        duration: f64,
        position: [f64; 3],
        rotation: [f64; 3],
    ) -> Option<()> {
        if !(duration.is_finite() && duration > 0.0) {
            return None;
        }
        let o = self.obstacles.get_mut(index)?;
        let (from, from_rotation) = o.placement_at(time);
        o.keyframes = vec![
            Keyframe {
                time,
                position: from,
                rotation: from_rotation,
            },
            Keyframe {
                time: time + duration,
                position,
                rotation,
            },
        ];
        Some(())
    }

    /// Whether any obstacle moves.
    pub fn any_moving(&self) -> bool {
        self.obstacles.iter().any(Obstacle::moves)
    }

    /// Upper bound of the speed of any solid point during `[t0, t1]`, m/s.
    pub fn max_speed(&self, t0: f64, t1: f64) -> f64 {
        self.obstacles
            .iter()
            .zip(&self.shapes)
            .map(|(o, s)| o.max_speed(t0, t1, f64::from(s.bounding_radius())))
            .fold(0.0, f64::max)
    }

    /// The solids of the substep from `t0` to `t1` seconds.
    pub fn state(&self, t0: f64, t1: f64) -> SolidState<'_> {
        let dt = t1 - t0;
        let motion = self
            .obstacles
            .iter()
            .map(|o| {
                let (p0, r0) = o.placement_at(t0);
                let (p1, r1) = o.placement_at(t1);
                if (p0 == p1 && r0 == r1) || dt <= 0.0 {
                    return None;
                }
                let m = rotation_matrix(r0) * rotation_matrix(r1).transpose();
                let a = (DMat3::IDENTITY - m) * (1.0 / dt);
                let b = (DVec3::from(p1) - DVec3::from(p0)) / dt;
                Some((a.as_mat3(), b.as_vec3()))
            })
            .collect();
        SolidState {
            shapes: &self.shapes,
            poses0: self.obstacles.iter().map(|o| o.pose_at(t0)).collect(),
            poses1: self.obstacles.iter().map(|o| o.pose_at(t1)).collect(),
            motion,
        }
    }
}

/// The obstacles of one substep: poses at its start and end, and their rigid motion over it.
#[derive(Clone, Debug)]
pub struct SolidState<'a> {
    /// The fields, in scene order.
    pub shapes: &'a [ShapeSdf],
    /// Poses at the substep's start.
    pub poses0: Vec<Pose>,
    /// Poses at the substep's end (what the grid passes see).
    pub poses1: Vec<Pose>,
    /// Per obstacle, `(A, b)` of the velocity `v(x) = A·(x − c1) + b` (module docs); `None` for an
    /// obstacle at rest during the substep.
    pub motion: Vec<Option<(Mat3, Vec3)>>,
}

impl SolidState<'_> {
    /// Signed distance of obstacle `o` at world point `x` at the substep's end.
    #[inline]
    pub fn phi_of(&self, o: usize, x: Vec3) -> f32 {
        self.shapes[o].eval(self.poses1[o].to_local(x))
    }

    /// Signed distance of the union of obstacles at `x` (the smallest), and which obstacle gives
    /// it; `(f32::INFINITY, 0)` without obstacles.
    #[inline]
    pub fn nearest(&self, x: Vec3) -> (f32, usize) {
        let mut best = (f32::INFINITY, 0);
        for o in 0..self.shapes.len() {
            let d = self.phi_of(o, x);
            if d < best.0 {
                best = (d, o);
            }
        }
        best
    }

    /// Signed distance of the union at `x`, metres.
    #[inline]
    pub fn phi(&self, x: Vec3) -> f32 {
        self.nearest(x).0
    }

    /// Velocity of obstacle `o`'s material at `x` (module docs), m/s.
    #[inline]
    pub fn velocity_of(&self, o: usize, x: Vec3) -> Vec3 {
        match self.motion[o] {
            Some((a, b)) => a * (x - self.poses1[o].translation) + b,
            None => Vec3::ZERO,
        }
    }

    /// Velocity of the nearest obstacle's material at `x`, m/s.
    #[inline]
    pub fn velocity(&self, x: Vec3) -> Vec3 {
        let (_, o) = self.nearest(x);
        if self.shapes.is_empty() {
            Vec3::ZERO
        } else {
            self.velocity_of(o, x)
        }
    }

    /// Unit outward normal of the union at `x`: central differences of φ with step `h` metres
    /// (works for every shape and for unions). Falls back to +y where the differences vanish.
    pub fn gradient(&self, x: Vec3, h: f32) -> Vec3 {
        let d = |e: Vec3| self.phi(x + e * h) - self.phi(x - e * h);
        let g = Vec3::new(d(Vec3::X), d(Vec3::Y), d(Vec3::Z));
        g.try_normalize().unwrap_or(Vec3::Y)
    }
}

/// Fraction of segment `[a, b]` where the level set is negative, from its end values.
#[inline]
fn fraction_inside_1d(a: f32, b: f32) -> f32 {
    match (a < 0.0, b < 0.0) {
        (true, true) => 1.0,
        (true, false) => a / (a - b),
        (false, true) => b / (b - a),
        (false, false) => 0.0,
    }
}

/// Fraction of a square (a grid face) inside the solid, from φ at its four corners in cyclic order
/// (Bridson 2015, §7.1.3 "fraction inside"; Batty, Bertails & Bridson 2007): the zero level of
/// the bilinear φ is approximated by straight cuts between the edge crossings, one, two (adjacent
/// or, for a saddle, opposite by the sign of the mean) or three corners inside. Continuous in the
/// corner values, and exact for a plane cutting off one corner, half the face or all but one corner.
pub fn face_fraction_inside(phi: [f32; 4]) -> f32 {
    let inside = phi.iter().filter(|&&p| p < 0.0).count();
    // Rotate the corners so that `p[0]` is the first corner of the kind the case is about.
    let rotated = |start: usize| -> [f32; 4] { std::array::from_fn(|n| phi[(start + n) % 4]) };
    match inside {
        4 => 1.0,
        3 => {
            let s = phi.iter().position(|&p| p >= 0.0).unwrap_or(0);
            let p = rotated(s);
            let a = 1.0 - fraction_inside_1d(p[0], p[3]);
            let b = 1.0 - fraction_inside_1d(p[0], p[1]);
            1.0 - 0.5 * a * b
        }
        2 => {
            // First inside corner whose successor is outside.
            let s = (0..4)
                .find(|&n| phi[n] < 0.0 && phi[(n + 1) % 4] >= 0.0)
                .unwrap_or(0);
            let p = rotated(s);
            if p[2] < 0.0 {
                // Opposite corners 0 and 2 inside: a saddle, resolved by the mean.
                if p.iter().sum::<f32>() < 0.0 {
                    // The outside corners 1 and 3 are cut off.
                    let c1 = (1.0 - fraction_inside_1d(p[0], p[1]))
                        * (1.0 - fraction_inside_1d(p[2], p[1]));
                    let c3 = (1.0 - fraction_inside_1d(p[0], p[3]))
                        * (1.0 - fraction_inside_1d(p[2], p[3]));
                    1.0 - 0.5 * (c1 + c3)
                } else {
                    let c0 = fraction_inside_1d(p[0], p[1]) * fraction_inside_1d(p[0], p[3]);
                    let c2 = fraction_inside_1d(p[2], p[1]) * fraction_inside_1d(p[2], p[3]);
                    0.5 * (c0 + c2)
                }
            } else {
                // Corners 0 and 3 inside (3 precedes 0 cyclically): a band along edge 3–0.
                0.5 * (fraction_inside_1d(p[0], p[1]) + fraction_inside_1d(p[3], p[2]))
            }
        }
        1 => {
            let s = phi.iter().position(|&p| p < 0.0).unwrap_or(0);
            let p = rotated(s);
            0.5 * fraction_inside_1d(p[0], p[1]) * fraction_inside_1d(p[0], p[3])
        }
        _ => 0.0,
    }
}

/// How far (as a fraction of Δx) the solid is grown for the face fractions: a face that lies on
/// the solid's surface (a wall one cell thick aligned with the grid) must count as closed, not as
/// open by the rounding of φ ≈ 0.
pub const FACE_INFLATE: f32 = 1e-3;

/// Open fraction `w ∈ [0, 1]` of a face whose corners have solid distances `phi` (cyclic order)
/// on a grid of cell size `dx`: `1 − inside`, with the solid grown by [`FACE_INFLATE`]·Δx.
#[inline]
pub fn face_open_fraction(phi: [f32; 4], dx: f32) -> f32 {
    let e = FACE_INFLATE * dx;
    (1.0 - face_fraction_inside(phi.map(|p| p - e))).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn boxed(size: [f64; 3]) -> Obstacle {
        Obstacle {
            shape: ObstacleShape::Box { size },
            center: [0.0; 3],
            rotation: [0.0; 3],
            keyframes: vec![],
        }
    }

    #[test]
    fn analytic_distances() {
        let b = ShapeSdf::new(
            &ObstacleShape::Box {
                size: [2.0, 4.0, 6.0],
            },
            0.1,
        );
        assert!((b.eval(Vec3::ZERO) + 1.0).abs() < 1e-6);
        assert!((b.eval(Vec3::new(3.0, 0.0, 0.0)) - 2.0).abs() < 1e-6);
        // Corner region: Euclidean distance to the corner (1, 2, 3).
        let d = b.eval(Vec3::new(4.0, 6.0, 3.0));
        assert!((d - 5.0).abs() < 1e-5, "{d}");
        let s = ShapeSdf::new(&ObstacleShape::Sphere { radius: 0.5 }, 0.1);
        assert!((s.eval(Vec3::new(0.0, 2.0, 0.0)) - 1.5).abs() < 1e-6);
        let c = ShapeSdf::new(
            &ObstacleShape::Cylinder {
                radius: 1.0,
                height: 2.0,
                axis: Axis::Z,
            },
            0.1,
        );
        assert!((c.eval(Vec3::new(3.0, 0.0, 0.0)) - 2.0).abs() < 1e-6);
        assert!((c.eval(Vec3::new(0.0, 0.0, 3.0)) - 2.0).abs() < 1e-6);
        assert!((c.eval(Vec3::new(0.0, 0.2, 0.0)) + 0.8).abs() < 1e-6);
        assert!((c.eval(Vec3::new(4.0, 0.0, 5.0)) - 5.0).abs() < 1e-5);
    }

    #[test]
    fn euler_order_is_x_then_y_then_z() {
        // Rx(90) takes y to z; then Rz(90) leaves z alone. Rz first would take y to −x.
        let r = rotation_matrix([90.0, 0.0, 90.0]);
        let v = r * DVec3::Y;
        assert!((v - DVec3::Z).length() < 1e-12, "{v}");
    }

    #[test]
    fn keyframes_interpolate_linearly_and_hold_at_the_ends() {
        let mut o = boxed([1.0; 3]);
        o.keyframes = vec![
            Keyframe {
                time: 1.0,
                position: [0.0; 3],
                rotation: [0.0; 3],
            },
            Keyframe {
                time: 3.0,
                position: [2.0, 0.0, 0.0],
                rotation: [0.0, 90.0, 0.0],
            },
        ];
        assert_eq!(o.placement_at(0.0), ([0.0; 3], [0.0; 3]));
        assert_eq!(o.placement_at(2.0), ([1.0, 0.0, 0.0], [0.0, 45.0, 0.0]));
        assert_eq!(o.placement_at(9.0), ([2.0, 0.0, 0.0], [0.0, 90.0, 0.0]));
        // |Δp|/Δt + Δθ/Δt·r = 1 + (π/4)·r.
        let v = o.max_speed(1.5, 1.6, 2.0);
        assert!((v - (1.0 + std::f64::consts::FRAC_PI_4 * 2.0)).abs() < 1e-12);
        assert_eq!(o.max_speed(3.5, 4.0, 2.0), 0.0);
    }

    #[test]
    fn rigid_velocity_carries_points_along() {
        let mut o = boxed([1.0; 3]);
        o.keyframes = vec![
            Keyframe {
                time: 0.0,
                position: [0.0; 3],
                rotation: [0.0; 3],
            },
            Keyframe {
                time: 1.0,
                position: [1.0, 2.0, 0.0],
                rotation: [0.0, 0.0, 30.0],
            },
        ];
        let set = ObstacleSet::new(&[o.clone()], 0.1);
        let (t0, t1) = (0.2, 0.3);
        let st = set.state(t0, t1);
        // A material point at local l: x1 = T1 l, x0 = T0 l; v(x1)·dt = x1 − x0.
        let l = Vec3::new(0.3, -0.2, 0.1);
        let (x0, x1) = (o.pose_at(t0).to_world(l), o.pose_at(t1).to_world(l));
        let v = st.velocity_of(0, x1);
        assert!((v * 0.1 - (x1 - x0)).length() < 1e-6, "{v}");
        // At rest before the motion starts.
        let rest = ObstacleSet::new(&[boxed([1.0; 3])], 0.1);
        assert_eq!(rest.state(0.0, 0.1).velocity(Vec3::ONE), Vec3::ZERO);
    }

    #[test]
    fn face_fractions_of_planes_are_exact() {
        let approx = |a: f32, b: f32| (a - b).abs() < 1e-6;
        assert_eq!(face_fraction_inside([-1.0; 4]), 1.0);
        assert_eq!(face_fraction_inside([1.0; 4]), 0.0);
        // A plane x = 0.3 (inside for x < 0.3) over the unit square, corners (0,0),(1,0),(1,1),(0,1).
        let plane = |c: [f32; 2], n: [f32; 2], d: f32| {
            [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0f32]]
                .map(|p| n[0] * (p[0] - c[0]) + n[1] * (p[1] - c[1]) - d)
        };
        assert!(approx(
            face_fraction_inside(plane([0.3, 0.0], [1.0, 0.0], 0.0)),
            0.3
        ));
        assert!(approx(
            face_fraction_inside(plane([0.0, 0.7], [0.0, 1.0], 0.0)),
            0.7
        ));
        // Diagonal cut x + y = 0.5: a corner triangle of area 1/8; x + y = 1.5: all but 1/8.
        let s = std::f32::consts::FRAC_1_SQRT_2;
        assert!(approx(
            face_fraction_inside(plane([0.5, 0.0], [s, s], 0.0)),
            0.125
        ));
        assert!(approx(
            face_fraction_inside(plane([1.5, 0.0], [s, s], 0.0)),
            0.875
        ));
        // Every rotation of the corners gives the same answer (the case split is symmetric).
        let p = [-0.3, 0.2, 0.5, -0.1];
        let f = face_fraction_inside(p);
        for r in 1..4 {
            let q: [f32; 4] = std::array::from_fn(|n| p[(n + r) % 4]);
            assert!(approx(face_fraction_inside(q), f), "rotation {r}");
        }
        // A face lying on a solid's surface (φ = 0 at all corners) is closed.
        assert_eq!(face_open_fraction([0.0; 4], 0.1), 0.0);
    }

    /// Σ (1 − w) Δx² over a grid plane through a sphere is its cross-section π r², to < 1 % with the
    /// fractions wherever the sphere sits relative to the grid, while the staircase count (a face
    /// closed when its centre is inside) errs by several times more for some placements.
    #[test]
    fn face_fractions_measure_a_sphere_section() {
        let (r, dx, n) = (0.37f32, 0.05f32, 20usize);
        let sdf = ShapeSdf::Sphere { radius: r };
        let (mut worst_frac, mut worst_stairs) = (0.0f64, 0.0f64);
        for shift in 0..16 {
            let s = shift as f32 / 16.0 * dx;
            let c = Vec3::new(0.5 + s, 0.5 + 0.37 * s, 0.5);
            let plane_z = 0.5 + 0.013;
            let (mut frac, mut stairs) = (0.0f64, 0.0f64);
            for j in 0..n {
                for i in 0..n {
                    let at = |a: usize, b: usize| {
                        sdf.eval(Vec3::new(a as f32 * dx, b as f32 * dx, plane_z) - c)
                    };
                    let phi = [at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)];
                    frac += f64::from(1.0 - face_open_fraction(phi, dx));
                    let centre = Vec3::new((i as f32 + 0.5) * dx, (j as f32 + 0.5) * dx, plane_z);
                    stairs += f64::from(u8::from(sdf.eval(centre - c) < 0.0));
                }
            }
            let dz = f64::from(plane_z - c.z);
            let exact = std::f64::consts::PI * (f64::from(r).powi(2) - dz * dz);
            let cell = f64::from(dx * dx);
            worst_frac = worst_frac.max((frac * cell - exact).abs() / exact);
            worst_stairs = worst_stairs.max((stairs * cell - exact).abs() / exact);
        }
        assert!(worst_frac < 0.01, "fractions err by {worst_frac}");
        assert!(
            worst_stairs > 2.0 * worst_frac,
            "staircase {worst_stairs} should be worse than fractions {worst_frac}"
        );
    }

    #[test]
    fn move_to_starts_from_the_pose_at_that_time_and_holds_the_target() {
        let mut set = ObstacleSet::new(
            &[Obstacle {
                shape: ObstacleShape::Sphere { radius: 0.1 },
                center: [0.5, 0.5, 0.5],
                rotation: [0.0; 3],
                keyframes: vec![],
            }],
            0.05,
        );
        assert!(!set.any_moving());
        set.move_to(0, 1.0, 0.5, [0.5, 0.3, 0.5], [0.0, 90.0, 0.0])
            .expect("obstacle 0");
        assert!(set.any_moving());
        let o = &set.obstacles[0];
        assert_eq!(o.placement_at(1.0), ([0.5, 0.5, 0.5], [0.0; 3]));
        assert_eq!(o.placement_at(1.25), ([0.5, 0.4, 0.5], [0.0, 45.0, 0.0]));
        assert_eq!(o.placement_at(9.0), ([0.5, 0.3, 0.5], [0.0, 90.0, 0.0]));
        // The CFL bound sees the motion: 0.2 m in 0.5 s, plus a quarter turn of the radius.
        let v = set.max_speed(1.0, 1.5);
        assert!(
            (v - (0.4 + std::f64::consts::FRAC_PI_2 * 0.1 / 0.5)).abs() < 1e-6,
            "{v}"
        );
        assert!(set.move_to(1, 1.0, 0.5, [0.0; 3], [0.0; 3]).is_none());
        assert!(set.move_to(0, 1.0, 0.0, [0.0; 3], [0.0; 3]).is_none());
    }
}
