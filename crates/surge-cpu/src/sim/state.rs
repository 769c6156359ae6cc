//! Checkpoint support of the CPU backend: [`CpuSimulation::state`] and [`CpuSimulation::restore`].
//!
//! What determines the future: the particles (positions, velocities, APIC vectors), the face
//! velocities the next advection moves them through, the pressure (the next solve's warm start),
//! the clock (frame, time, substep count) and the particle capacity. Everything else is rebuilt
//! from those before it is read in the next substep (bins, weights, cell types, the saved copy,
//! valid flags, solver work vectors). G2P's cached trilinear sample is not stored: a restored
//! simulation starts with it invalid and advection samples the same field at the same positions,
//! which gives the same bits (the resume-identity tests check this).

use surge_core::{Scene, SimState, Transfer};

use super::{CpuError, CpuSimulation};

impl CpuSimulation {
    /// The state at the current frame boundary (see the module docs), particles in their order.
    pub fn state(&self) -> SimState {
        SimState {
            frame: self.frame,
            time: self.time,
            substeps: self.substeps_total,
            max_particles: self.max_particles,
            positions: self.particles.positions.clone(),
            velocities: self.particles.velocities.clone(),
            affine: self.particles.affine.clone(),
            face_velocity: self.field.velocity.clone(),
            pressure: self.field.pressure.clone(),
            backend_words: Vec::new(),
        }
    }

    /// A simulation of `scene` continuing from `state` (taken by [`Self::state`] with the same
    /// scene). Every array length is checked against the scene's grid and transfer first; a state
    /// that does not fit is refused ([`CpuError::BadState`]).
    pub fn restore(scene: &Scene, state: SimState) -> Result<Self, CpuError> {
        let mut sim = Self::from_particles(scene, Vec::new(), Vec::new())?;
        let g = sim.grid;
        let bad = |m: String| Err(CpuError::BadState(m));
        let n = state.positions.len();
        if state.velocities.len() != n {
            return bad(format!(
                "{n} positions but {} velocities",
                state.velocities.len()
            ));
        }
        let apic = scene.solver.transfer == Transfer::Apic;
        for a in &state.affine {
            if a.len() != if apic { n } else { 0 } {
                return bad(format!(
                    "{} APIC vectors for {n} particles with transfer {:?}",
                    a.len(),
                    scene.solver.transfer
                ));
            }
        }
        for (axis, f) in state.face_velocity.iter().enumerate() {
            if f.len() != g.face_count(axis) {
                return bad(format!(
                    "{} face velocities on axis {axis}, the grid has {}",
                    f.len(),
                    g.face_count(axis)
                ));
            }
        }
        if state.pressure.len() != g.cell_count() {
            return bad(format!(
                "{} pressures, the grid has {} cells",
                state.pressure.len(),
                g.cell_count()
            ));
        }
        if n as u64 > state.max_particles {
            return bad(format!(
                "{n} particles exceed the capacity of {}",
                state.max_particles
            ));
        }
        if !state.time.is_finite() || state.time < 0.0 {
            return bad(format!("simulated time {}", state.time));
        }
        sim.particles.positions = state.positions;
        sim.particles.velocities = state.velocities;
        sim.particles.affine = state.affine;
        sim.field.velocity = state.face_velocity;
        sim.field.pressure = state.pressure;
        sim.frame = state.frame;
        sim.time = state.time;
        sim.substeps_total = state.substeps;
        // The capacity a fresh run of this scene has (declared, else the seeded particles plus
        // what the emitters can add over `time.frames`), so that a resumed bake's checkpoints
        // equal the uninterrupted bake's; never below the checkpoint's, which held these particles.
        let fresh = scene.solver.max_particles.unwrap_or_else(|| {
            (crate::seed::seed_particles(scene).len() as u64).saturating_add(scene.emission_bound())
        });
        sim.max_particles = fresh.max(state.max_particles);
        sim.scratch.sampled_valid = false;
        Ok(sim)
    }
}
