//! Pass 1: move particles through the divergence-free grid velocity with the midpoint rule (RK2),
//! then clamp them into the domain (walls are solid; obstacles and their push-out come later).

use glam::Vec3;
use rayon::prelude::*;
use surge_core::Grid;

use crate::field::FaceArrays;
use crate::interp::Lattices;

/// Fraction of a cell that keeps clamped particles off the walls, so every particle lies strictly
/// inside the domain.
pub const WALL_MARGIN: f32 = 1e-3;

/// Advances `positions` (world metres) by `dt` seconds through `velocity` (m/s), RK2 midpoint.
pub fn advect_particles(grid: &Grid, velocity: &FaceArrays, dt: f32, positions: &mut [Vec3]) {
    advect_particles_from(grid, velocity, dt, positions, None);
}

/// [`advect_particles`], where `start`, when given, holds the trilinear velocity at each particle's current position (what the
/// first stage samples): G2P's linear fast path computes exactly that value for the same field and
/// positions, so the step hands it over instead of sampling the field twice.
pub fn advect_particles_from(
    grid: &Grid,
    velocity: &FaceArrays,
    dt: f32,
    positions: &mut [Vec3],
    start: Option<&[Vec3]>,
) {
    let margin = WALL_MARGIN * grid.dx;
    let ext = grid.extent();
    let lo = Vec3::splat(margin);
    let hi = Vec3::new(ext[0], ext[1], ext[2]) - Vec3::splat(margin);
    let lattices = Lattices::new(grid);
    let stage2 = |x: &mut Vec3, v1: Vec3| {
        let mid = (*x + v1 * (0.5 * dt)).clamp(lo, hi);
        let v2 = lattices.velocity(velocity, mid);
        *x = (*x + v2 * dt).clamp(lo, hi);
    };
    match start {
        Some(v) => positions
            .par_iter_mut()
            .zip(v.par_iter())
            .for_each(|(x, &v1)| stage2(x, v1)),
        None => positions.par_iter_mut().for_each(|x| {
            let v1 = lattices.velocity(velocity, *x);
            stage2(x, v1);
        }),
    }
}
