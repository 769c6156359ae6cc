//! Emitters, nozzles and sinks (`[[emitter]]`, `[[sink]]`; the rate is defined in
//! [`surge_core::emitter`]), run at the end of every substep `(t0, t1]`: sinks remove, then
//! emitters add, then the nozzles set the velocity inside active emitters.
//!
//! Emission depends on time only: an emitter is a window onto a block of liquid moving at **v**,
//! whose jittered lattice (`particles_per_cell` points per cell volume, one per sub-cell when that
//! count is a cube, jittered by a counter-based hash of (seed, emitter, lattice cell, sample) as in
//! [`crate::seed`]) is translated by **v**·(t − start). The lattice points whose entry time into
//! the region lies in the substep's part of `(start, stop]` are emitted at their positions at `t1`
//! with velocity **v**. The batch of a substep is a pure function of `(scene, t0, t1)`, computed
//! serially in a fixed order, so it is thread-count independent (and a GPU host can compute it
//! too). Sinks compact the particle arrays stably: the survivors keep their order.

use glam::Vec3;
use rayon::prelude::*;
use surge_core::emitter::{Emitter, Region, active_window};
use surge_core::{Scene, Transfer};

use crate::ParticleBuffers;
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
    let margin = crate::advect::WALL_MARGIN * grid.dx;
    let ext = grid.extent();
    let (x_lo, x_hi) = (
        Vec3::splat(margin),
        Vec3::new(ext[0], ext[1], ext[2]) - Vec3::splat(margin),
    );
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
                    // Clamped as CpuSimulation::from_particles clamps (f32, off the walls).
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

/// Removes the particles inside a sink active in `(t0, t1]`, keeping the order of the others
/// (positions, velocities and the APIC vectors alike). Returns how many it removed.
pub fn apply_sinks(scene: &Scene, t0: f64, t1: f64, particles: &mut ParticleBuffers) -> usize {
    let active: Vec<&Region> = scene
        .sink
        .iter()
        .filter(|s| active_window(s.start, s.stop, t0, t1).is_some())
        .map(|s| &s.region)
        .collect();
    if active.is_empty() {
        return 0;
    }
    let keep: Vec<bool> = particles
        .positions
        .par_iter()
        .map(|&x| !active.iter().any(|r| inside(r, x)))
        .collect();
    let n = particles.positions.len();
    compact(&mut particles.positions, &keep);
    compact(&mut particles.velocities, &keep);
    for a in &mut particles.affine {
        if a.len() == n {
            compact(a, &keep);
        }
    }
    n - particles.positions.len()
}

/// Stable compaction: keeps `v[i]` where `keep[i]`, in order.
fn compact<T: Copy>(v: &mut Vec<T>, keep: &[bool]) {
    let mut w = 0;
    for r in 0..v.len() {
        if keep[r] {
            v[w] = v[r];
            w += 1;
        }
    }
    v.truncate(w);
}

/// The nozzles: particles inside an emitter active in `(t0, t1]` take its velocity (and a zero
/// APIC affine part, the gradient of a uniform flow). Later emitters win where regions overlap.
pub fn apply_nozzles(scene: &Scene, t0: f64, t1: f64, particles: &mut ParticleBuffers) {
    let active: Vec<(&Emitter, Vec3)> = scene
        .emitter
        .iter()
        .filter(|e| active_window(e.start, e.stop, t0, t1).is_some())
        .map(|e| {
            let v = e.velocity.map(|c| c as f32);
            (e, Vec3::from_array(v))
        })
        .collect();
    if active.is_empty() {
        return;
    }
    let apic = scene.solver.transfer == Transfer::Apic;
    let ParticleBuffers {
        positions,
        velocities,
        affine,
    } = particles;
    let hit: Vec<Option<Vec3>> = positions
        .par_iter()
        .map(|&x| {
            active
                .iter()
                .rev()
                .find(|(e, _)| inside(&e.region, x))
                .map(|&(_, v)| v)
        })
        .collect();
    for (p, h) in hit.iter().enumerate() {
        if let Some(v) = h {
            velocities[p] = *v;
            if apic {
                for a in affine.iter_mut() {
                    if let Some(c) = a.get_mut(p) {
                        *c = Vec3::ZERO;
                    }
                }
            }
        }
    }
}

/// What the end of a substep changed: particles removed by sinks and added by emitters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EndOfSubstep {
    /// Particles the sinks removed.
    pub removed: usize,
    /// Particles the emitters added.
    pub emitted: usize,
}

/// The end of the substep `(t0, t1]`: sinks, then emitters, then nozzles. Fails, changing nothing
/// but the sinks' removals, with `Err(needed)` when the emitted particles would take the live
/// count beyond `max_particles` (`needed` is the count they would make).
pub fn end_of_substep(
    scene: &Scene,
    t0: f64,
    t1: f64,
    max_particles: u64,
    particles: &mut ParticleBuffers,
) -> Result<EndOfSubstep, u64> {
    if scene.emitter.is_empty() && scene.sink.is_empty() {
        return Ok(EndOfSubstep::default());
    }
    let removed = apply_sinks(scene, t0, t1, particles);
    let (x, v) = emit_all(scene, t0, t1);
    let n = particles.positions.len();
    let needed = (n + x.len()) as u64;
    if needed > max_particles {
        return Err(needed);
    }
    let emitted = x.len();
    particles.positions.extend(x);
    particles.velocities.extend(v);
    for a in &mut particles.affine {
        if a.len() == n {
            a.resize(n + emitted, Vec3::ZERO);
        }
    }
    apply_nozzles(scene, t0, t1, particles);
    Ok(EndOfSubstep { removed, emitted })
}
