//! Pass 3: particle velocities to MAC faces (P2G), ALGORITHMS.md "Transfers".
//!
//! `u_f = Σ_p w_pf (u_p + c_p·(x_f − x_p)) / Σ_p w_pf`, with `c_p = 0` unless APIC. Each face gathers
//! over the bins of the cells its kernel reaches, in bin order: a fixed summation order, so the result
//! is the same on any thread count (the GPU twin gathers the same way). Faces no particle reaches get
//! velocity 0 and weight 0 (unknown until extrapolation).

use glam::Vec3;
use rayon::prelude::*;
use surge_core::{Grid, Kernel};

use crate::bin::CellBins;
use crate::field::FaceArrays;
use crate::kernel::{support, weight};

/// Particle inputs of P2G.
#[derive(Clone, Copy)]
pub struct P2gParticles<'a> {
    /// Positions, world metres.
    pub positions: &'a [Vec3],
    /// Velocities, m/s.
    pub velocities: &'a [Vec3],
    /// APIC affine vectors per component (`[0]` for u …), 1/s; `None` for PIC/FLIP.
    pub affine: Option<&'a [Vec<Vec3>; 3]>,
}

/// Writes face velocities and weight sums of every component.
pub fn particles_to_grid(
    grid: &Grid,
    kernel: Kernel,
    particles: P2gParticles<'_>,
    bins: &CellBins,
    velocity: &mut FaceArrays,
    weight_sum: &mut FaceArrays,
) {
    for axis in 0..3 {
        p2g_component(
            grid,
            kernel,
            axis,
            particles,
            bins,
            &mut velocity[axis],
            &mut weight_sum[axis],
        );
    }
}

/// Inclusive range of cells along one axis whose particles can reach a node at `g` (cells).
#[inline]
fn cell_range(g: f32, r: f32, n: usize) -> (usize, usize) {
    let lo = (g - r).floor().max(0.0) as usize;
    let hi = ((g + r).ceil() as i64 - 1).clamp(0, n as i64 - 1) as usize;
    (lo.min(n - 1), hi)
}

fn p2g_component(
    grid: &Grid,
    kernel: Kernel,
    axis: usize,
    particles: P2gParticles<'_>,
    bins: &CellBins,
    velocity: &mut [f32],
    weight_sum: &mut [f32],
) {
    let fd = grid.face_dims(axis);
    let offset = Grid::face_offset(axis);
    let r = support(kernel);
    let inv = 1.0 / grid.dx;
    let slab = fd[0] * fd[1];
    velocity
        .par_chunks_mut(slab)
        .zip(weight_sum.par_chunks_mut(slab))
        .enumerate()
        .for_each(|(k, (vel, wsum))| {
            let gz = k as f32 + offset[2];
            let (z0, z1) = cell_range(gz, r, grid.dims[2]);
            for j in 0..fd[1] {
                let gy = j as f32 + offset[1];
                let (y0, y1) = cell_range(gy, r, grid.dims[1]);
                for i in 0..fd[0] {
                    let gx = i as f32 + offset[0];
                    let (x0, x1) = cell_range(gx, r, grid.dims[0]);
                    let xf = Vec3::new(gx, gy, gz) * grid.dx;
                    let mut sw = 0.0f32;
                    let mut su = 0.0f32;
                    for cz in z0..=z1 {
                        for cy in y0..=y1 {
                            for cx in x0..=x1 {
                                for &p in bins.cell(grid.cell_index(cx, cy, cz)) {
                                    let p = p as usize;
                                    let xp = particles.positions[p];
                                    let w = weight(kernel, xp.x * inv - gx)
                                        * weight(kernel, xp.y * inv - gy)
                                        * weight(kernel, xp.z * inv - gz);
                                    if w > 0.0 {
                                        let mut up = particles.velocities[p][axis];
                                        if let Some(c) = particles.affine {
                                            up += c[axis][p].dot(xf - xp);
                                        }
                                        sw += w;
                                        su += w * up;
                                    }
                                }
                            }
                        }
                    }
                    let f = i + fd[0] * j;
                    wsum[f] = sw;
                    vel[f] = if sw > 0.0 { su / sw } else { 0.0 };
                }
            }
        });
}
