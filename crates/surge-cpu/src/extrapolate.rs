//! Pass 11: extrapolate known face velocities into unknown faces near the liquid, layer by layer:
//! each unknown face with a known neighbour (±1 along each axis of its own lattice) takes the average
//! of its known neighbours. Each layer reads only the previous layer's state (Jacobi order), so the
//! result does not depend on traversal order or thread count. Faces still unknown after the last layer
//! are set to 0.

use rayon::prelude::*;
use surge_core::Grid;

use crate::field::FaceArrays;

/// Extrapolates every component `layers` faces deep. `valid` is updated to mark the filled faces;
/// `tmp_values`/`tmp_valid` are scratch.
pub fn extrapolate_velocity(
    grid: &Grid,
    layers: u32,
    velocity: &mut FaceArrays,
    valid: &mut [Vec<u8>; 3],
    tmp_values: &mut Vec<f32>,
    tmp_valid: &mut Vec<u8>,
) {
    for axis in 0..3 {
        let fd = grid.face_dims(axis);
        let vel = &mut velocity[axis];
        let ok = &mut valid[axis];
        tmp_values.resize(vel.len(), 0.0);
        tmp_valid.resize(ok.len(), 0);
        for _ in 0..layers {
            // Each layer reads (vel, ok) and writes every face of (tmp_values, tmp_valid), then the
            // pairs swap: no per-layer copy of the arrays.
            let (src_v, src_ok) = (&*vel, &*ok);
            let changed = tmp_values
                .par_chunks_mut(fd[0] * fd[1])
                .zip(tmp_valid.par_chunks_mut(fd[0] * fd[1]))
                .enumerate()
                .map(|(k, (dst_v, dst_ok))| {
                    let mut changed = false;
                    for j in 0..fd[1] {
                        for i in 0..fd[0] {
                            let f = i + fd[0] * j;
                            let g0 = f + fd[0] * fd[1] * k;
                            dst_v[f] = src_v[g0];
                            dst_ok[f] = src_ok[g0];
                            if src_ok[g0] != 0 {
                                continue;
                            }
                            let mut sum = 0.0f32;
                            let mut n = 0u32;
                            let mut visit = |g: usize| {
                                if src_ok[g] != 0 {
                                    sum += src_v[g];
                                    n += 1;
                                }
                            };
                            if i > 0 {
                                visit(g0 - 1);
                            }
                            if i + 1 < fd[0] {
                                visit(g0 + 1);
                            }
                            if j > 0 {
                                visit(g0 - fd[0]);
                            }
                            if j + 1 < fd[1] {
                                visit(g0 + fd[0]);
                            }
                            if k > 0 {
                                visit(g0 - fd[0] * fd[1]);
                            }
                            if k + 1 < fd[2] {
                                visit(g0 + fd[0] * fd[1]);
                            }
                            if n > 0 {
                                dst_v[f] = sum / n as f32;
                                dst_ok[f] = 1;
                                changed = true;
                            }
                        }
                    }
                    changed
                })
                .reduce(|| false, |a, b| a || b);
            std::mem::swap(vel, tmp_values);
            std::mem::swap(ok, tmp_valid);
            if !changed {
                break;
            }
        }
        vel.par_iter_mut().zip(ok.par_iter()).for_each(|(v, &o)| {
            if o == 0 {
                *v = 0.0;
            }
        });
    }
}
