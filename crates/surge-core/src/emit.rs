//! The emission plan both backends follow: which particles the emitters add in a substep
//! `(t0, t1]` (the rate is defined in [`crate::emitter`]), and the region test sinks and nozzles
//! use. The CPU backend applies it in `surge_cpu::emit`, the GPU host uploads its batches.
//!
//! Emission depends on time only: an emitter is a window onto a block of liquid moving at **v**,
//! whose jittered lattice (`particles_per_cell` points per cell volume, one per sub-cell when that
//! count is a cube, jittered by a counter-based hash of (seed, emitter, lattice cell, sample) as in
//! [`crate::seed`]) is translated by **v**·(t − start). The lattice points whose entry time into
//! the region lies in the substep's part of `(start, stop]` are emitted at their positions at `t1`
//! with velocity **v**. The batch of a substep is a pure function of `(scene, t0, t1)`, computed
//! serially in a fixed order, so it is the same on any thread count and on either backend.

use glam::Vec3;

use crate::Scene;
use crate::emitter::{Region, active_window};
use crate::seed::{jitter, splitmix64};

/// Salt of the lattice-cell hash, so emitter lattices do not repeat the seeding pattern.
const EMITTER_SALT: u64 = 0x5EED_E317_7E40_0001;

/// Appends to `positions`/`velocities` (world metres, m/s) the particles emitter `index` of
/// `scene` adds in the substep `(t0, t1]` (seconds), at their positions at `t1`, clamped into the
/// domain like every particle. Returns how many it added.
pub fn emit_batch(
    scene: &Scene,
    index: usize,
    t0: f64,
    t1: f64,
    positions: &mut Vec<Vec3>,
    velocities: &mut Vec<Vec3>,
) -> usize {
    let Some(e) = scene.emitter.get(index) else {
        return 0;
    };
    let Some((a, b)) = active_window(e.start, e.stop, t0, t1) else {
        return 0;
    };
    let dx = scene.domain.cell_size;
    let ppc = scene.solver.particles_per_cell;
    let m = (f64::from(ppc).cbrt().round() as u32).max(1);
    let stratified = m * m * m == ppc;
    let v = e.velocity;
    // Lattice (fluid-frame) coordinates: q = x − v·(t − start). The points that can enter during
    // (a, b] lie in the region's bounding box shifted back by v·(τa … τb).
    let (ta, tb) = (a - e.start, b - e.start);
    let (lo, hi) = e.region.bounds();
    let cell_lo: [i64; 3] =
        std::array::from_fn(|k| ((lo[k] - (v[k] * ta).max(v[k] * tb)) / dx).floor() as i64 - 1);
    let cell_hi: [i64; 3] =
        std::array::from_fn(|k| ((hi[k] - (v[k] * ta).min(v[k] * tb)) / dx).floor() as i64 + 1);
    let grid = scene.grid();
    let (x_lo, x_hi) = grid.particle_bounds();
    let vel = Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32);
    let before = positions.len();
    let salt = splitmix64(EMITTER_SALT ^ index as u64);
    for k in cell_lo[2]..=cell_hi[2] {
        for j in cell_lo[1]..=cell_hi[1] {
            for i in cell_lo[0]..=cell_hi[0] {
                let cell = [i, j, k];
                let hash = splitmix64(
                    salt ^ splitmix64(i as u64 ^ splitmix64(j as u64 ^ splitmix64(k as u64))),
                );
                for s in 0..ppc {
                    let q: [f64; 3] = std::array::from_fn(|ax| {
                        // The seeding pattern (crate::seed): 1 % off the sub-cell faces.
                        let r =
                            0.01 + 0.98 * f64::from(jitter(scene.solver.seed, hash, s, ax as u32));
                        let frac = if stratified {
                            let sub = [s % m, (s / m) % m, s / (m * m)][ax];
                            (f64::from(sub) + r) / f64::from(m)
                        } else {
                            r
                        };
                        (cell[ax] as f64 + frac) * dx
                    });
                    let Some(tau) = e.region.entry_time(q, v) else {
                        continue;
                    };
                    if !(tau > ta && tau <= tb) {
                        continue;
                    }
                    let x: [f64; 3] = std::array::from_fn(|ax| q[ax] + v[ax] * (t1 - e.start));
                    // Clamped as the particles a simulation starts from are (f32, off the walls).
                    let x = Vec3::new(x[0] as f32, x[1] as f32, x[2] as f32).clamp(x_lo, x_hi);
                    positions.push(x);
                    velocities.push(vel);
                }
            }
        }
    }
    positions.len() - before
}

/// Every emitter's batch of the substep `(t0, t1]`, in emitter order (see [`emit_batch`]).
pub fn emit_all(scene: &Scene, t0: f64, t1: f64) -> (Vec<Vec3>, Vec<Vec3>) {
    let (mut x, mut v) = (Vec::new(), Vec::new());
    for index in 0..scene.emitter.len() {
        emit_batch(scene, index, t0, t1, &mut x, &mut v);
    }
    (x, v)
}

/// Whether world position `x` lies in `region` (computed in f64).
#[inline]
pub fn inside(region: &Region, x: Vec3) -> bool {
    region.contains([f64::from(x.x), f64::from(x.y), f64::from(x.z)])
}
