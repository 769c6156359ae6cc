//! Checkpoint support of the GPU backend: [`GpuSimulation::state`] and [`GpuSimulation::restore`],
//! and [`GpuSimulation::add_particles`], which continues from the state with the particles added.
//!
//! The state read back: the particles in their original order (positions, velocities and, with
//! APIC, the affine vectors, un-permuted through `ids`), the face velocities the next advection
//! reads, the pressure (the warm start, `f32`, stored exactly as `f64`), the clock, and three
//! backend words: `[0]` the pressure iterations the next frame records (`plan_iterations`),
//! `[1]` the viscosity iterations likewise, `[2]` the bits of the `f64` max speed that plans the
//! next frame's substeps. A restored simulation starts with the particles in their original
//! order and `ids` the identity; the bins are sorted by original id, so the results do not
//! depend on the slot order (`passes::reorder`).

use std::sync::Arc;

use glam::Vec3;
use surge_core::{Scene, SimState, Transfer};

use super::GpuSimulation;
use crate::{GpuError, Pipelines};

impl GpuSimulation {
    /// The state at the current frame boundary (blocking reads; see the module docs).
    pub fn state(&self, device: &wgpu::Device, queue: &wgpu::Queue) -> Result<SimState, GpuError> {
        let (positions, velocities) = self.read_particles(device, queue)?;
        let n = self.particle_count as usize;
        let mut affine: [Vec<Vec3>; 3] = Default::default();
        if self.scene.solver.transfer == Transfer::Apic {
            let ids: Vec<u32> = if self.permuted {
                self.read_ids(device, queue)?
            } else {
                (0..self.particle_count).collect()
            };
            for a in &mut affine {
                *a = vec![Vec3::ZERO; n];
            }
            for chunk in &self.particles.chunks {
                let c = chunk.count as usize;
                let words: Vec<[f32; 4]> = crate::transfer::read_named(
                    device,
                    queue,
                    &chunk.affine,
                    3 * c,
                    "particle affine velocities",
                )?;
                // Slots past the live particles (capacity for emitters) hold nothing.
                let live = c.min(n.saturating_sub(chunk.first as usize));
                for (axis, a) in affine.iter_mut().enumerate() {
                    for l in 0..live {
                        let w = words[axis * c + l];
                        let id = ids[chunk.first as usize + l] as usize;
                        a[id] = Vec3::new(w[0], w[1], w[2]);
                    }
                }
            }
        }
        let faces: Vec<f32> = crate::transfer::read_named(
            device,
            queue,
            &self.field.velocity,
            self.sizes.faces as usize,
            "face velocities",
        )?;
        let mut face_velocity: [Vec<f32>; 3] = Default::default();
        let mut at = 0;
        for (axis, f) in face_velocity.iter_mut().enumerate() {
            let len = self.grid.face_count(axis);
            *f = faces[at..at + len].to_vec();
            at += len;
        }
        let pressure: Vec<f32> = crate::transfer::read_named(
            device,
            queue,
            &self.field.pressure,
            self.sizes.cells as usize,
            "cell pressures",
        )?;
        Ok(SimState {
            frame: self.frame,
            time: self.time,
            substeps: 0,
            max_particles: u64::from(self.particle_count),
            positions,
            velocities,
            affine,
            face_velocity,
            pressure: pressure.into_iter().map(f64::from).collect(),
            backend_words: vec![
                u64::from(self.recorded_iterations),
                u64::from(self.viscosity_recorded),
                self.max_speed.to_bits(),
            ],
        })
    }

    /// A simulation of `scene` continuing from `state` (taken by [`Self::state`] with the same
    /// scene on the same device), on pipelines of its own. Array lengths are checked first
    /// ([`GpuError::InvalidScene`]).
    pub fn restore(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        scene: &Scene,
        state: SimState,
    ) -> Result<Self, GpuError> {
        Self::restored(device, queue, scene, state, None)
    }

    /// [`Self::restore`] on the device's shared `pipelines` (see [`Self::with_pipelines`]).
    pub fn restore_with_pipelines(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        scene: &Scene,
        state: SimState,
        pipelines: &Arc<Pipelines>,
    ) -> Result<Self, GpuError> {
        Self::restored(device, queue, scene, state, Some(pipelines))
    }

    fn restored(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        scene: &Scene,
        state: SimState,
        pipelines: Option<&Arc<Pipelines>>,
    ) -> Result<Self, GpuError> {
        let bad = |m: String| Err(GpuError::InvalidScene(format!("checkpoint state: {m}")));
        let grid = scene.grid();
        let n = state.positions.len();
        let apic = scene.solver.transfer == Transfer::Apic;
        if state.backend_words.len() != 3 {
            return bad(format!(
                "{} backend words, expected 3",
                state.backend_words.len()
            ));
        }
        if state
            .affine
            .iter()
            .any(|a| a.len() != if apic { n } else { 0 })
        {
            return bad(format!("APIC vectors do not match the {n} particles"));
        }
        for (axis, f) in state.face_velocity.iter().enumerate() {
            if f.len() != grid.face_count(axis) {
                return bad(format!("{} face velocities on axis {axis}", f.len()));
            }
        }
        if state.pressure.len() != grid.cell_count() {
            return bad(format!("{} pressures", state.pressure.len()));
        }
        let (x, v) = (&state.positions, &state.velocities);
        let mut sim = match pipelines {
            Some(p) => Self::from_particles_with_pipelines(device, queue, scene, x, v, p)?,
            None => Self::from_particles(device, queue, scene, x, v)?,
        };
        queue.write_buffer(
            &sim.field.velocity,
            0,
            bytemuck::cast_slice(&state.face_velocity.concat()),
        );
        let pressure: Vec<f32> = state.pressure.iter().map(|&p| p as f32).collect();
        queue.write_buffer(&sim.field.pressure, 0, bytemuck::cast_slice(&pressure));
        if apic {
            for chunk in &sim.particles.chunks {
                // A chunk's slots may run past the live particles (capacity for emitters); its
                // affine buffer holds three blocks of `chunk.count` slots each.
                let r = (chunk.first as usize).min(n)..(chunk.range().end as usize).min(n);
                for (axis, a) in state.affine.iter().enumerate() {
                    let words: Vec<[f32; 4]> =
                        a[r.clone()].iter().map(|x| [x.x, x.y, x.z, 0.0]).collect();
                    let offset = axis as u64 * u64::from(chunk.count) * 16;
                    queue.write_buffer(&chunk.affine, offset, bytemuck::cast_slice(&words));
                }
            }
        }
        let w = &state.backend_words;
        sim.recorded_iterations = u32::try_from(w[0]).unwrap_or(u32::MAX);
        sim.viscosity_recorded = u32::try_from(w[1]).unwrap_or(u32::MAX);
        sim.max_speed = f64::from_bits(w[2]);
        sim.frame = state.frame;
        sim.time = state.time;
        Ok(sim)
    }

    /// Control from code between frames (no frame in flight): adds particles (world metres, m/s)
    /// after the existing ones, checked and clamped as on the CPU backend
    /// ([`surge_core::start::added`]; `CpuSimulation::add_particles` is the twin), with a zero APIC
    /// affine part. The particle buffers have no room to spare in general, so this continues from
    /// the simulation's [`Self::state`] with the particles appended, on new buffers and the same
    /// pipelines, as a resumed checkpoint does: it reads every particle back and writes them again
    /// (a cost of the particle count, not a per-frame one). What the state does not hold is carried
    /// over: the obstacles' motion set from code ([`Self::move_obstacle`]) and the reorder setting.
    /// The next frame's substeps are planned with the added particles' speeds too.
    pub fn add_particles(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        positions: Vec<Vec3>,
        velocities: Vec<Vec3>,
    ) -> Result<(), GpuError> {
        self.check_no_frame_in_flight()?;
        let (x, v) = surge_core::start::added(
            &self.scene,
            self.particle_count as usize,
            positions,
            velocities,
        )
        .map_err(GpuError::InvalidParticles)?;
        if x.is_empty() {
            return Ok(());
        }
        let mut state = self.state(device, queue)?;
        let speed = surge_core::start::max_speed(&v);
        let n = x.len();
        state.positions.extend(x);
        state.velocities.extend(v);
        if self.scene.solver.transfer == Transfer::Apic {
            for a in &mut state.affine {
                a.resize(a.len() + n, Vec3::ZERO);
            }
        }
        let planned = f64::from_bits(state.backend_words[2]);
        state.backend_words[2] = planned.max(speed).to_bits();
        let pipelines = self.pipelines.clone();
        let mut sim = Self::restored(device, queue, &self.scene, state, Some(&pipelines))?;
        if let (Some(new), Some(old)) = (&mut sim.obstacles, &self.obstacles) {
            new.follow(device, old)?;
        }
        sim.reorder = self.reorder;
        *self = sim;
        Ok(())
    }
}
