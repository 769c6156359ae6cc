//! The step's obstacle hooks: what a scene with `[[obstacle]]`s records in addition to,
//! or in place of, the plain passes. Without obstacles none of this exists and the step is the
//! unweighted one, bit for bit.
//!
//! Poses change per substep while `params` is per frame, so [`Obstacles::plan_frame`] writes the
//! records of every substep of the frame into `frame_records` (the host knows n and Δt then), and
//! each substep copies its slice into the current record buffer before the solid pass. Static
//! obstacles are written once.

use std::sync::Arc;

use surge_core::gpu_obstacle::{GpuObstacle, GpuSolidInfo, gpu_mesh_values, gpu_obstacles};
use surge_core::{ObstacleSet, Scene};

use crate::buffers::{FieldBuffers, ParticleBuffers, ScratchBuffers};
use crate::kernel::ChunkBindGroup;
use crate::passes::solid::{SolidBuffers, SolidGridPass, SolidPass};
use crate::sim::MAX_SUBSTEPS_PER_FRAME;
use crate::{GpuError, Pipelines};

const RECORD: u64 = std::mem::size_of::<GpuObstacle>() as u64;
const INFO: u64 = std::mem::size_of::<GpuSolidInfo>() as u64;

/// The obstacles of a GPU simulation: their fields, pipelines, bind groups and per-substep records.
#[derive(Debug)]
pub(crate) struct Obstacles {
    pub(crate) set: ObstacleSet,
    pub(crate) buffers: SolidBuffers,
    pub(crate) pass: Arc<SolidPass>,
    pub(crate) grid_pass: Arc<SolidGridPass>,
    pub(crate) groups: Vec<ChunkBindGroup>,
    /// The grid passes' bind group, made by [`Self::bind_grid`] once the projection's face θ and
    /// jump exist (they may depend on the ghost-fluid surface, which is created after the
    /// obstacles because its face weights start from their open fractions).
    grid_bind: Option<wgpu::BindGroup>,
    /// Every substep's records of the current frame (moving obstacles only), then their infos.
    frame_records: Option<wgpu::Buffer>,
    /// Whether any obstacle moves: static ones have their grid fields computed once, here.
    pub(crate) moving: bool,
}

impl Obstacles {
    /// The obstacles of `scene` (`None` without any), with the records of time 0 written, on the
    /// device's shared solid pipelines from `pipelines` (compiled at the first scene with obstacles).
    /// The grid passes are bound later, by [`Self::bind_grid`].
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        pipelines: &Pipelines,
        scene: &Scene,
        params: &wgpu::Buffer,
        particles: &ParticleBuffers,
        scratch: &ScratchBuffers,
    ) -> Result<Option<Self>, GpuError> {
        if scene.obstacles.is_empty() {
            return Ok(None);
        }
        let set = ObstacleSet::new(&scene.obstacles, scene.domain.cell_size);
        let records = gpu_obstacles(&set, 0.0, 0.0).ok_or(GpuError::Limit {
            what: "obstacle mesh samples",
            need: "more than 2^32 values".into(),
            limit: format!("{}", u32::MAX),
        })?;
        let count = records.len() as u32;
        let mesh_values = gpu_mesh_values(&set);
        let buffers = SolidBuffers::new(device, &scene.grid(), count, particles, &mesh_values);
        buffers.write(queue, &records);
        let (pass, grid_pass) = pipelines.obstacles()?;
        let groups = pass.bind(device, params, &buffers, particles, &scratch.status);
        let moving = set.any_moving();
        if !moving {
            // The solid never changes: its node φ, open fractions (and zero solid velocities)
            // once, for every substep. The grid passes read dims and Δx from params, which the
            // host otherwise writes first at `begin_frame`.
            let grid_params = crate::params::gpu_params(scene, &scene.grid(), 0, 0.0);
            queue.write_buffer(params, 0, bytemuck::bytes_of(&grid_params));
            let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("surge.solid_static"),
            });
            pass.record_grid(&mut encoder, &groups, &scene.grid());
            queue.submit([encoder.finish()]);
        }
        let frame_records = if moving {
            Some(frame_records(device, count)?)
        } else {
            None
        };
        Ok(Some(Self {
            set,
            buffers,
            pass,
            grid_pass,
            groups,
            grid_bind: None,
            frame_records,
            moving,
        }))
    }

    /// Binds the grid passes: their projection divides the pressure difference across a
    /// fluid–air face by `theta` and adds `jump` on the air side ([`SolidGridPass::bind`]: the
    /// ghost-fluid surface's θ and surface tension's jump, or all 1 and all 0 without them).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn bind_grid(
        &mut self,
        device: &wgpu::Device,
        params: &wgpu::Buffer,
        field: &FieldBuffers,
        scratch: &ScratchBuffers,
        theta: &wgpu::Buffer,
        jump: &wgpu::Buffer,
    ) {
        self.grid_bind =
            Some(
                self.grid_pass
                    .bind(device, params, &self.buffers, field, scratch, theta, jump),
            );
    }

    /// The grid passes' bind group ([`Self::bind_grid`], which the simulation's creation calls
    /// before anything is recorded).
    pub(crate) fn grid_bind(&self) -> &wgpu::BindGroup {
        self.grid_bind
            .as_ref()
            .expect("the grid passes are bound when the simulation is created")
    }

    /// [`ObstacleSet::move_to`] on this copy of the obstacles: obstacle `index` moves from its
    /// pose at `time` to the given one by `time + duration`. A scene whose obstacles were all at
    /// rest gets its per-substep records buffer now (its solid was computed once), so from the next
    /// frame on the solid passes run every substep. `None` for no such obstacle.
    pub(crate) fn move_to(
        &mut self,
        device: &wgpu::Device,
        index: usize,
        time: f64,
        duration: f64,
        position: [f64; 3],
        rotation: [f64; 3],
    ) -> Option<Result<(), GpuError>> {
        self.set
            .move_to(index, time, duration, position, rotation)?;
        Some(self.start_moving(device))
    }

    /// Takes over the motion of `from`, the obstacles of the simulation this one replaces (the
    /// same scene): their keyframes, as [`Self::move_to`] may have changed them, and whether they
    /// move.
    pub(crate) fn follow(&mut self, device: &wgpu::Device, from: &Self) -> Result<(), GpuError> {
        for (o, f) in self.set.obstacles.iter_mut().zip(&from.set.obstacles) {
            o.keyframes.clone_from(&f.keyframes);
        }
        if from.moving {
            self.start_moving(device)?;
        }
        Ok(())
    }

    /// From the next frame on, the solid passes run every substep (nothing when they do already).
    fn start_moving(&mut self, device: &wgpu::Device) -> Result<(), GpuError> {
        if !self.moving {
            self.frame_records = Some(frame_records(device, self.buffers.count)?);
            self.moving = true;
        }
        Ok(())
    }

    /// Largest solid speed during `[t0, t1]`, m/s.
    pub(crate) fn max_speed(&self, t0: f64, t1: f64) -> f64 {
        self.set.max_speed(t0, t1)
    }

    /// Writes the records of the frame's `n` substeps of `dt` from `time` (as the CPU backend
    /// steps: substep s runs from `time + s·dt`, accumulated, to that plus `dt`).
    pub(crate) fn plan_frame(&self, queue: &wgpu::Queue, time: f64, dt: f64, n: u32) {
        let Some(buffer) = &self.frame_records else {
            return;
        };
        let count = self.buffers.count as usize;
        let mut bytes: Vec<u8> = Vec::with_capacity(n as usize * (count * RECORD as usize + 16));
        let mut t = time;
        for _ in 0..n.min(MAX_SUBSTEPS_PER_FRAME) {
            let records = gpu_obstacles(&self.set, t, t + dt).unwrap_or_default();
            let info = GpuSolidInfo {
                count: count as u32,
                moving: u32::from(records.iter().any(|r| r.kind[2] != 0)),
                min_open: surge_core::obstacle::MIN_OPEN,
                margin: surge_core::obstacle::PUSH_MARGIN,
            };
            bytes.extend_from_slice(bytemuck::cast_slice(&records));
            bytes.extend_from_slice(bytemuck::bytes_of(&info));
            t += dt;
        }
        queue.write_buffer(buffer, 0, &bytes);
    }

    /// Records substep `s`'s copy of its records into the current buffers (moving obstacles).
    pub(crate) fn record_substep_records(&self, encoder: &mut wgpu::CommandEncoder, s: u32) {
        let Some(buffer) = &self.frame_records else {
            return;
        };
        if !self.moving {
            return;
        }
        let records = u64::from(self.buffers.count) * RECORD;
        let at = u64::from(s.min(MAX_SUBSTEPS_PER_FRAME - 1)) * (records + INFO);
        encoder.copy_buffer_to_buffer(buffer, at, &self.buffers.obstacles, 0, records);
        encoder.copy_buffer_to_buffer(buffer, at + records, &self.buffers.info, 0, INFO);
    }
}

/// The buffer of every substep's records and infos of a frame, for `count` moving obstacles
/// (refused when it exceeds the device's `max_buffer_size`).
fn frame_records(device: &wgpu::Device, count: u32) -> Result<wgpu::Buffer, GpuError> {
    let bytes = (u64::from(count) * RECORD + INFO) * u64::from(MAX_SUBSTEPS_PER_FRAME);
    let limit = device.limits().max_buffer_size;
    if bytes > limit {
        return Err(GpuError::Limit {
            what: "moving obstacles' records (one per obstacle and substep of a frame)",
            need: format!("{bytes} bytes for {count} obstacles"),
            limit: format!("max_buffer_size {limit} bytes"),
        });
    }
    Ok(crate::alloc::buffer(
        device,
        &wgpu::BufferDescriptor {
            label: Some("surge.obstacle_frame_records"),
            size: bytes,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        },
    ))
}
