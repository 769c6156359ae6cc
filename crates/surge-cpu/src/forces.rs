//! Pass 6: body forces. `u += g Δt` on every face particles informed (weight > 0).

use rayon::prelude::*;

use crate::field::FaceArrays;

/// Adds `gravity·dt` (m/s², s) to every face with a positive P2G weight.
pub fn apply_gravity(
    gravity: [f32; 3],
    dt: f32,
    weight_sum: &FaceArrays,
    velocity: &mut FaceArrays,
) {
    for axis in 0..3 {
        let dv = gravity[axis] * dt;
        if dv == 0.0 {
            continue;
        }
        velocity[axis]
            .par_iter_mut()
            .zip(weight_sum[axis].par_iter())
            .for_each(|(u, &w)| {
                if w > 0.0 {
                    *u += dv;
                }
            });
    }
}
