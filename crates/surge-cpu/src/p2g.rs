//! Pass 3: particle velocities to MAC faces (P2G), ALGORITHMS.md "Transfers".
//!
//! `u_f = Σ_p w_pf (u_p + c_p·(x_f − x_p)) / Σ_p w_pf`, with `c_p = 0` unless APIC. Faces no particle
//! reaches get velocity 0 and weight 0 (unknown until extrapolation).
//!
//! Deterministic parallel scatter: particles are taken cell layer by cell layer (z) in bin order. The
//! kernel of a particle in layer k writes face layers k−1 ..= k+1 (linear) or k−1 ..= k+2 (quadratic),
//! so layers k ≡ phase (mod 3 or 4) write disjoint face layers and run in parallel, phase after phase.
//! Every face therefore receives its terms in one fixed order (phase, then cell, then bin order),
//! whatever the thread count. The GPU twin may gather instead; the contract is the same sums.

use glam::Vec3;
use rayon::prelude::*;
use surge_core::{Grid, Kernel};

use crate::bin::CellBins;
use crate::field::FaceArrays;
use crate::kernel::Stencil;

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

/// Face layers `first ..` of one array that a task may write.
struct Window<'a> {
    first: usize,
    layers: Vec<&'a mut [f32]>,
}

/// Splits `array` (layers of `slab` faces) into the windows of the cell layers `k ≡ phase`.
fn windows(
    array: &mut [f32],
    slab: usize,
    phase: usize,
    colors: usize,
    nz: usize,
) -> Vec<Window<'_>> {
    let mut layers: Vec<Option<&mut [f32]>> = array.chunks_mut(slab).map(Some).collect();
    let count = layers.len();
    (phase..nz)
        .step_by(colors)
        .map(|k| {
            let first = k.saturating_sub(1);
            let last = (k + colors - 1).min(count);
            Window {
                first,
                layers: (first..last).filter_map(|l| layers[l].take()).collect(),
            }
        })
        .collect()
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
    let colors = match kernel {
        Kernel::Linear => 3,
        Kernel::Quadratic => 4,
    };
    let [nx, ny, nz] = grid.dims;
    let inv = 1.0 / grid.dx;
    for a in 0..3 {
        velocity[a].fill(0.0);
        weight_sum[a].fill(0.0);
    }
    let fd = [0, 1, 2].map(|a| grid.face_dims(a));
    for phase in 0..colors {
        let [vu, vv, vw] = velocity;
        let [wu, wv, ww] = weight_sum;
        let vel = [vu, vv, vw]
            .into_iter()
            .enumerate()
            .map(|(a, v)| windows(v, fd[a][0] * fd[a][1], phase, colors, nz));
        let wts = [wu, wv, ww]
            .into_iter()
            .enumerate()
            .map(|(a, v)| windows(v, fd[a][0] * fd[a][1], phase, colors, nz));
        let mut tasks: Vec<(usize, Vec<(Window<'_>, Window<'_>)>)> = (phase..nz)
            .step_by(colors)
            .map(|k| (k, Vec::with_capacity(3)))
            .collect();
        for (vw, ww) in vel.zip(wts) {
            for ((_, task), pair) in tasks.iter_mut().zip(vw.into_iter().zip(ww)) {
                task.push(pair);
            }
        }
        tasks.par_iter_mut().for_each(|(k, comps)| {
            for j in 0..ny {
                for i in 0..nx {
                    for &p in bins.cell(grid.cell_index(i, j, *k)) {
                        let p = p as usize;
                        let xp = particles.positions[p];
                        for (axis, (vel, wts)) in comps.iter_mut().enumerate() {
                            let o = Grid::face_offset(axis);
                            let d = fd[axis];
                            let st = [0, 1, 2].map(|c| Stencil::new(kernel, xp[c] * inv - o[c]));
                            let up = particles.velocities[p][axis];
                            let c = particles.affine.map(|c| c[axis][p]);
                            for mz in 0..st[2].len {
                                let nk = st[2].base + mz as i32;
                                if nk < 0 || nk as usize >= d[2] {
                                    continue;
                                }
                                let layer = nk as usize - vel.first;
                                for my in 0..st[1].len {
                                    let nj = st[1].base + my as i32;
                                    if nj < 0 || nj as usize >= d[1] {
                                        continue;
                                    }
                                    let wyz = st[1].w[my] * st[2].w[mz];
                                    for mx in 0..st[0].len {
                                        let ni = st[0].base + mx as i32;
                                        if ni < 0 || ni as usize >= d[0] {
                                            continue;
                                        }
                                        let w = st[0].w[mx] * wyz;
                                        if w <= 0.0 {
                                            continue;
                                        }
                                        let value = match c {
                                            Some(c) => {
                                                let xf = Vec3::new(
                                                    ni as f32 + o[0],
                                                    nj as f32 + o[1],
                                                    nk as f32 + o[2],
                                                ) * grid.dx;
                                                up + c.dot(xf - xp)
                                            }
                                            None => up,
                                        };
                                        let f = ni as usize + d[0] * nj as usize;
                                        vel.layers[layer][f] += w * value;
                                        wts.layers[layer][f] += w;
                                    }
                                }
                            }
                        }
                    }
                }
            }
        });
    }
    for a in 0..3 {
        velocity[a]
            .par_iter_mut()
            .zip(weight_sum[a].par_iter())
            .for_each(|(u, &w)| {
                *u = if w > 0.0 { *u / w } else { 0.0 };
            });
    }
}
