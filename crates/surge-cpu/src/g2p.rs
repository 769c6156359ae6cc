//! Pass 12: grid to particles (G2P), docs/NUMERICS.md, "Kernels and transfers".
//!
//! PIC: `u_p = I(u_new)`. FLIP blend: `u_p ← α(u_p + I(u_new − u_old)) + (1 − α) I(u_new)`,
//! α = `flip_ratio`. APIC (Jiang et al. 2015) on the MAC grid: `u_p = I(u_new)` and one affine vector
//! per component, `c = Σ_f ∇w_pf u_f` for the linear kernel and `c = D⁻¹ Σ_f w_pf u_f (x_f − x_p)`,
//! D = Δx²/4, for the quadratic B-spline.

use glam::{Vec3, Vec4};
use rayon::prelude::*;
use surge_core::{Grid, Kernel, Transfer};

use crate::advect::QUADS_PER_TASK;
use crate::field::FaceArrays;
use crate::interp::{Lattices, for_each_node};

/// Transfer settings of G2P.
#[derive(Clone, Copy, Debug)]
pub struct G2pSettings {
    /// Scheme.
    pub transfer: Transfer,
    /// FLIP share (used by [`Transfer::Flip`]).
    pub flip_ratio: f32,
    /// Kernel.
    pub kernel: Kernel,
}

/// Whether G2P with `settings` (and APIC affine vectors or not) samples the new field with
/// [`Trilinear`](crate::interp::Trilinear), so that [`grid_to_particles`] can report that sample for the next advection.
pub fn samples_trilinear(settings: G2pSettings) -> bool {
    settings.kernel == Kernel::Linear && settings.transfer != Transfer::Apic
}

/// Updates particle velocities (and APIC affine vectors when `affine` is given) from the grid.
pub fn grid_to_particles(
    grid: &Grid,
    settings: G2pSettings,
    velocity: &FaceArrays,
    velocity_old: &FaceArrays,
    positions: &[Vec3],
    velocities: &mut [Vec3],
    affine: Option<&mut [Vec<Vec3>; 3]>,
) {
    grid_to_particles_sampling(
        grid,
        settings,
        velocity,
        velocity_old,
        positions,
        velocities,
        affine,
        None,
    );
}

/// [`grid_to_particles`], where `sampled`, when given (only where [`samples_trilinear`] holds),
/// receives the trilinear sample of `velocity` at each particle: the first stage of the next
/// substep's advection ([`crate::advect::advect_particles_from`]).
#[allow(clippy::too_many_arguments)]
pub fn grid_to_particles_sampling(
    grid: &Grid,
    settings: G2pSettings,
    velocity: &FaceArrays,
    velocity_old: &FaceArrays,
    positions: &[Vec3],
    velocities: &mut [Vec3],
    affine: Option<&mut [Vec<Vec3>; 3]>,
    sampled: Option<&mut [Vec3]>,
) {
    let inv_dx = 1.0 / grid.dx;
    let alpha = match settings.transfer {
        Transfer::Flip => settings.flip_ratio,
        Transfer::Pic | Transfer::Apic => 0.0,
    };
    let kernel = settings.kernel;
    let update = |axis: usize, x: Vec3, v: &mut f32, c: Option<&mut Vec3>| {
        let mut pic = 0.0f32;
        let mut delta = 0.0f32;
        let mut affine = Vec3::ZERO;
        for_each_node(grid, kernel, axis, x, |f, w, grad, node| {
            let un = velocity[axis][f];
            pic += w * un;
            if alpha > 0.0 {
                delta += w * (un - velocity_old[axis][f]);
            }
            if c.is_some() {
                affine += match kernel {
                    // ∇w in 1/m: the stencil's derivative is per cell.
                    Kernel::Linear => grad * (un * inv_dx),
                    Kernel::Quadratic => {
                        let o = Grid::face_offset(axis);
                        let xf = Vec3::new(
                            node[0] as f32 + o[0],
                            node[1] as f32 + o[1],
                            node[2] as f32 + o[2],
                        ) * grid.dx;
                        (xf - x) * (w * un * 4.0 * inv_dx * inv_dx)
                    }
                };
            }
        });
        *v = if alpha > 0.0 {
            alpha * (*v + delta) + (1.0 - alpha) * pic
        } else {
            pic
        };
        if let Some(c) = c {
            *c = affine;
        }
    };
    match affine {
        Some(c) => {
            let [cu, cv, cw] = c;
            velocities
                .par_iter_mut()
                .zip(positions.par_iter())
                .zip(
                    cu.par_iter_mut()
                        .zip(cv.par_iter_mut())
                        .zip(cw.par_iter_mut()),
                )
                .for_each(|((v, &x), ((cu, cv), cw))| {
                    update(0, x, &mut v.x, Some(cu));
                    update(1, x, &mut v.y, Some(cv));
                    update(2, x, &mut v.z, Some(cw));
                });
        }
        None if kernel == Kernel::Linear => {
            // Fast path: one set of trilinear taps per particle for all three components, the
            // same weights for the new and the saved field.
            let lattices = Lattices::new(grid);
            let blend = |x: Vec3, v: &mut Vec3| -> Vec3 {
                let st = lattices.all(x);
                let mut pic = Vec3::ZERO;
                for axis in 0..3 {
                    if alpha > 0.0 {
                        let (p, old) = st[axis].sample_pair(&velocity[axis], &velocity_old[axis]);
                        pic[axis] = p;
                        v[axis] = alpha * (v[axis] + (p - old)) + (1.0 - alpha) * p;
                    } else {
                        let p = st[axis].sample(&velocity[axis]);
                        pic[axis] = p;
                        v[axis] = p;
                    }
                }
                pic
            };
            // Four particles at a time through the four-lane sampler: lane by lane the same
            // operations as `blend`, so the same bits.
            let blend4 = |x: [Vec3; 4], v: &mut [Vec3]| -> [Vec3; 4] {
                let st = lattices.all4(x);
                let mut pic = [Vec4::ZERO; 3];
                for axis in 0..3 {
                    let mut now = Vec4::new(v[0][axis], v[1][axis], v[2][axis], v[3][axis]);
                    if alpha > 0.0 {
                        let (p, old) = st[axis].sample_pair(&velocity[axis], &velocity_old[axis]);
                        pic[axis] = p;
                        now = alpha * (now + (p - old)) + (1.0 - alpha) * p;
                    } else {
                        let p = st[axis].sample(&velocity[axis]);
                        pic[axis] = p;
                        now = p;
                    }
                    for (l, n) in now.to_array().into_iter().enumerate() {
                        v[l][axis] = n;
                    }
                }
                [0, 1, 2, 3].map(|l| Vec3::new(pic[0][l], pic[1][l], pic[2][l]))
            };
            let n = QUADS_PER_TASK * 4;
            let mut scratch = Vec::new();
            let sampled = match sampled {
                Some(s) => s,
                // Without a caller's buffer the samples go to a throw-away one, so that both
                // cases run one loop.
                None => {
                    scratch.resize(positions.len(), Vec3::ZERO);
                    &mut scratch[..]
                }
            };
            velocities
                .par_chunks_mut(n)
                .zip(positions.par_chunks(n))
                .zip(sampled.par_chunks_mut(n))
                .for_each(|((v, x), s)| {
                    let mut vs = v.chunks_exact_mut(4);
                    let mut xs = x.chunks_exact(4);
                    let mut ss = s.chunks_exact_mut(4);
                    for ((v, x), s) in (&mut vs).zip(&mut xs).zip(&mut ss) {
                        s.copy_from_slice(&blend4([x[0], x[1], x[2], x[3]], v));
                    }
                    let rest = vs.into_remainder().iter_mut().zip(xs.remainder());
                    for ((v, &x), s) in rest.zip(ss.into_remainder()) {
                        *s = blend(x, v);
                    }
                });
        }
        None => velocities
            .par_iter_mut()
            .zip(positions.par_iter())
            .for_each(|(v, &x)| {
                update(0, x, &mut v.x, None);
                update(1, x, &mut v.y, None);
                update(2, x, &mut v.z, None);
            }),
    }
}
