//! The complete state of a running simulation, as the backends hand it to a checkpoint and take it
//! back on resume (`surge run --checkpoint-every N`, `--resume`; the file format is in
//! `surge_io::checkpoint`).
//!
//! Everything that determines the future bit for bit is here; what is not here is recomputed
//! identically. The random numbers need no state: seeding and emission jitter come from a
//! counter-based hash keyed by `solver.seed` (docs/NUMERICS.md, "Seeding"), and emission is a pure
//! function of the scene and the simulated time ([`crate::emit`]).

use glam::Vec3;

use crate::Scene;

/// A simulation's state at a frame boundary. Particles are in their original order (the order of
/// the frame files). Units: positions world metres, velocities m/s, APIC vectors 1/s, face
/// velocities m/s, pressure Pa.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct SimState {
    /// Frames completed (the checkpoint's frame).
    pub frame: u32,
    /// Simulated time, seconds (exactly `frame / fps`).
    pub time: f64,
    /// Substeps run since frame 0.
    pub substeps: u64,
    /// The particle capacity fixed at the start.
    pub max_particles: u64,
    /// Particle positions, world metres.
    pub positions: Vec<Vec3>,
    /// Particle velocities, m/s.
    pub velocities: Vec<Vec3>,
    /// APIC affine vectors per velocity component, 1/s (each empty unless the transfer is APIC).
    pub affine: [Vec<Vec3>; 3],
    /// The MAC face velocities the next substep advects through (u, v, w), m/s.
    pub face_velocity: [Vec<f32>; 3],
    /// Cell-centred pressure, Pa: the next pressure solve's warm start (the GPU keeps `f32`,
    /// stored here exactly as `f64`).
    pub pressure: Vec<f64>,
    /// Backend-specific words, documented by the backend that writes them (the GPU: its plan of
    /// recorded solver iterations and the max speed that plans the next frame); empty on the CPU.
    pub backend_words: Vec<u64>,
}

/// The 64-bit FNV-1a hash of `bytes`.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// The hash a checkpoint records of its scene: FNV-1a (64-bit) of the `Debug` text of the parsed
/// [`Scene`] with `time.frames` set to 0, so that `--frames` (or editing `frames`) does not change
/// it while every other setting does. The parsed scene, not the file bytes: comments and key
/// order do not matter, every value does (floats print in their shortest exact form).
pub fn scene_hash(scene: &Scene) -> u64 {
    let mut s = scene.clone();
    s.time.frames = 0;
    fnv1a64(format!("{s:?}").as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hash_ignores_frames_but_not_physics() {
        let a = Scene::dam_break();
        let mut b = a.clone();
        b.time.frames += 7;
        assert_eq!(scene_hash(&a), scene_hash(&b));
        b.physics.gravity[1] *= 1.0 + 1e-9;
        assert_ne!(scene_hash(&a), scene_hash(&b));
        // FNV-1a's published test vector.
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
    }
}
