//! Surface reconstruction from particles: a smoothed particle level set (Zhu & Bridson 2005,
//! "Animating sand as a fluid", §3) sampled on a node grid, meshed by marching tetrahedra.
//!
//! - [`particle_level_set`] samples φ(x) = |x − x̄(x)| − r on nodes at spacing `h`, where x̄ is the
//!   kernel-weighted mean of the particles within the kernel radius R (kernel k(s) = max(0, 1 − s²)³,
//!   s = |x − x_p| / R). φ < 0 is liquid. Nodes with no particle within R get φ = R.
//! - The sampled field is filtered [`SurfaceParams::smoothing`] times by the separable filter
//!   (w, 1 − 2w, w) along x, y, z (edges replicated; w = 1/4 at the default resolution), which removes the bumps of the particles'
//!   jitter and keeps a flat surface where it is; the result is capped at the raw φ +
//!   [`SurfaceParams::keep`], so that droplets and thin jets keep a core.
//! - The level set is intersected with the domain box (φ ← max(φ, box(x)), box(x) the max-norm
//!   signed distance to the box, > 0 outside), and one layer of nodes lies outside the walls, so every
//!   mesh is closed: where the liquid touches a wall the mesh is capped by a face lying on the wall.
//! - [`march`] triangulates the zero set with marching tetrahedra on the Kuhn (Freudenthal)
//!   triangulation of each cube (six tetrahedra around the cube's main diagonal, the same in every
//!   cube), which has no ambiguous cases: the mesh is a closed 2-manifold by construction, wound
//!   counter-clockwise seen from outside, with per-vertex normals from ∇φ (outward).
//!
//! Everything is deterministic and independent of the thread count: rayon works on z-layers whose
//! outputs are concatenated in order, and every float sum runs in a fixed order.

mod level_set;
mod march;

pub use level_set::particle_level_set;
pub use march::march;
/// The types shared with the GPU twin live in the core.
pub use surge_core::surface::{
    KEEP_PER_RADIUS, KERNEL_PER_RADIUS, LevelSet, Mesh, MeshTopology, RADIUS_PER_SPACING,
    SMOOTHING_PASSES, SurfaceParams, smoothing_for,
};

use glam::Vec3;

/// Meshes particles in the box `[0, domain]` (metres): [`particle_level_set`] then [`march`].
pub fn mesh_particles(positions: &[Vec3], domain: Vec3, params: &SurfaceParams) -> Mesh {
    march(&particle_level_set(positions, domain, params))
}
