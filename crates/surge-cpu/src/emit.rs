//! Emitters, nozzles and sinks (`[[emitter]]`, `[[sink]]`; the rate is defined in
//! [`surge_core::emitter`]), run at the end of every substep `(t0, t1]`: sinks remove, then
//! emitters add, then the nozzles set the velocity inside active emitters.
//!
//! Which particles the emitters add is the emission plan of [`surge_core::emit`], shared with the
//! GPU backend and re-exported here ([`emit_batch`], [`emit_all`], [`inside`]): a pure function
//! of `(scene, t0, t1)`, computed serially in a fixed order. This module applies it to the
//! particle buffers. Sinks compact the particle arrays stably: the survivors keep their order.

use glam::Vec3;
use rayon::prelude::*;
use surge_core::emitter::{Emitter, Region, active_window};
use surge_core::{Scene, Transfer};

pub use surge_core::emit::{emit_all, emit_batch, inside};

use crate::ParticleBuffers;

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
