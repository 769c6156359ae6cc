//! Pass 1: move particles through the divergence-free grid velocity with the midpoint rule (RK2),
//! then clamp them into the domain (walls are solid; obstacles and their push-out come later).

use glam::Vec3;
use rayon::prelude::*;
use surge_core::Grid;

use crate::field::FaceArrays;
use crate::interp::Lattices;

pub use surge_core::grid::WALL_MARGIN;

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
    // Four particles at a time through the four-lane sampler (the same bits as one at a time).
    let stage2_4 = |x: &mut [Vec3], v1: [Vec3; 4]| {
        let mid = [0, 1, 2, 3].map(|l| (x[l] + v1[l] * (0.5 * dt)).clamp(lo, hi));
        let v2 = lattices.velocity4(velocity, mid);
        for l in 0..4 {
            x[l] = (x[l] + v2[l] * dt).clamp(lo, hi);
        }
    };
    let quad = |x: &[Vec3]| [x[0], x[1], x[2], x[3]];
    match start {
        Some(v) => positions
            .par_chunks_mut(QUADS_PER_TASK * 4)
            .zip(v.par_chunks(QUADS_PER_TASK * 4))
            .for_each(|(x, v1)| {
                let mut xs = x.chunks_exact_mut(4);
                let mut vs = v1.chunks_exact(4);
                for (x, v1) in (&mut xs).zip(&mut vs) {
                    stage2_4(x, quad(v1));
                }
                for (x, &v1) in xs.into_remainder().iter_mut().zip(vs.remainder()) {
                    stage2(x, v1);
                }
            }),
        None => positions.par_chunks_mut(QUADS_PER_TASK * 4).for_each(|x| {
            let mut xs = x.chunks_exact_mut(4);
            for x in &mut xs {
                let v1 = lattices.velocity4(velocity, quad(x));
                stage2_4(x, v1);
            }
            for x in xs.into_remainder() {
                let v1 = lattices.velocity(velocity, *x);
                stage2(x, v1);
            }
        }),
    }
}

/// Groups of four particles per rayon task in the four-lane loops of advection and G2P: big
/// enough that the task overhead disappears, small enough to balance two to a few dozen threads.
pub(crate) const QUADS_PER_TASK: usize = 256;
