//! The end of a substep with emitters and sinks (`shaders/emit.wgsl`; CPU twin
//! `surge_cpu::emit::end_of_substep`): sinks compact the particles stably, emitters append the
//! substep's batch, nozzles set the velocity inside active emitters — in the CPU's order.
//!
//! # Who computes what
//! Emission depends on time only, so the host computes each substep's batch at
//! [`EmitState::plan_frame`] with the emission plan both backends share
//! ([`surge_core::emit::emit_all`], at the same f64 substep times `(t0, t1]` as the CPU backend's
//! `CpuSimulation::advance_frame`): bit-identical positions. The frame's batches go up in one upload, with a 32-byte row per substep
//! ([`StepRow`]: where its batch lies, which sinks and emitters are active); each substep copies
//! its row into the `step` buffer the kernels read.
//!
//! # The live count
//! Sinks make it data dependent, so it lives on the GPU: `state[0]`, copied into the parameter
//! block's `particle_count` after every change (a 4-byte `copy_buffer_to_buffer`), which is what
//! every particle pass tests its threads against. The particle passes dispatch the chunk's
//! capacity (threads past the live count return at once); the kernels here dispatch the host's
//! upper bound, the frame's starting count plus what it emitted so far. The host learns the count
//! from the frame block once per frame ([`crate::GpuSimulation::finish_frame`]).
//!
//! # Order
//! The sinks' compaction is stable (keep flags, integer prefix sums, scatter to the rank), the
//! batch is appended in emitter order, so slot i holds the CPU's particle i: frames compare with
//! the CPU's particle by particle. The reorder pass is off for these scenes (it would have to
//! renumber the original ids at every removal); `ids` stays the identity.
//!
//! # Limits
//! One particle chunk (the compaction scatters across the whole buffer), at most 32 emitters and
//! 32 sinks (activity masks of one word). Sphere tests are f32 on the GPU (see the shader).

use glam::Vec3;
use surge_core::Scene;
use surge_core::emitter::{Region, active_window};
use surge_core::gpu::{GpuParams, WORKGROUP_SIZE};

use crate::buffers::{ParticleBuffers, plain_storage};
use crate::kernel::{Binding, ComputeKernel};
use crate::timestamps::{Encoder, TimedEncoder};
use crate::{GpuError, MAX_SUBSTEPS_PER_FRAME, pass_module};

/// Most emitters, and most sinks, the GPU runs (one mask bit each).
pub const MAX_REGIONS: usize = 32;

/// Bytes of the `state` words: live count, overflow flag, count needed, substep of the overflow.
pub const STATE_BYTES: u64 = 16;

/// One substep's row (`Step` in `shaders/emit.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct StepRow {
    /// First batch entry of the substep.
    pub batch_offset: u32,
    /// Particles the substep emits.
    pub batch_len: u32,
    /// Bit s: sink s active.
    pub sink_mask: u32,
    /// Bit e: emitter e active.
    pub emitter_mask: u32,
    /// Substep index within the frame.
    pub substep: u32,
    /// Particle capacity.
    pub capacity: u32,
    /// Sinks of the scene.
    pub sinks: u32,
    /// Emitters of the scene.
    pub emitters: u32,
}

/// One region (`Region` in `shaders/emit.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
struct RegionRow {
    lo: [f32; 4],
    hi: [f32; 4],
    velocity: [f32; 4],
}

/// The smallest f32 not below `v`: for an f32 x, `x >= v` (in f64) ⇔ `x >= up(v)` and
/// `x < v` ⇔ `x < up(v)`, so box tests in f32 equal the CPU's in f64.
fn up(v: f64) -> f32 {
    let f = v as f32;
    if f64::from(f) < v { f.next_up() } else { f }
}

fn region_row(r: &Region, velocity: [f64; 3]) -> RegionRow {
    let v = velocity.map(|c| c as f32);
    let velocity = [v[0], v[1], v[2], 0.0];
    match r {
        Region::Box { min, max } => RegionRow {
            lo: [up(min[0]), up(min[1]), up(min[2]), 0.0],
            hi: [up(max[0]), up(max[1]), up(max[2]), 0.0],
            velocity,
        },
        Region::Sphere { center, radius } => RegionRow {
            lo: [center[0] as f32, center[1] as f32, center[2] as f32, 1.0],
            hi: [(radius * radius) as f32, 0.0, 0.0, 0.0],
            velocity,
        },
    }
}

/// What the end of a substep records (from the frame plan).
#[derive(Clone, Copy, Debug, Default)]
struct Planned {
    row: StepRow,
    /// Upper bound of the live count before this substep's end (frame start + emitted so far).
    bound: u32,
    /// The substep's t1, seconds (for the overflow error).
    t1: f64,
}

/// The pipelines of emitters and sinks (`emit.wgsl`'s entry points): what simulations on one
/// device share ([`crate::Pipelines`]).
#[derive(Debug)]
pub struct EmitKernels {
    flag_scan: ComputeKernel,
    scan_top: ComputeKernel,
    scatter: ComputeKernel,
    append: ComputeKernel,
    append_count: ComputeKernel,
    nozzle: ComputeKernel,
}

impl EmitKernels {
    /// Compiles the entry points.
    pub fn new(device: &wgpu::Device) -> Self {
        let module = pass_module!(device, "emit");
        let kernel = |entry: &str| ComputeKernel::new(device, &module, "emit", entry, &BINDINGS);
        Self {
            flag_scan: kernel("flag_scan"),
            scan_top: kernel("scan_top"),
            scatter: kernel("scatter"),
            append: kernel("append"),
            append_count: kernel("append_count"),
            nozzle: kernel("nozzle"),
        }
    }
}

/// The buffers and per-frame plan of a simulation's emitters and sinks, on shared pipelines.
#[derive(Debug)]
pub struct EmitState {
    kernels: std::sync::Arc<EmitKernels>,
    bindings: Vec<wgpu::Buffer>,
    group: wgpu::BindGroup,
    /// `StepRow`s of the frame (MAX_SUBSTEPS_PER_FRAME rows).
    rows: wgpu::Buffer,
    /// The `state` words.
    pub state: wgpu::Buffer,
    /// Batch entries (position, velocity pairs) the batch buffer holds room for: a bound of what
    /// one frame emits.
    batch_room: u64,
    params: wgpu::Buffer,
    positions: wgpu::Buffer,
    velocities: wgpu::Buffer,
    affine: wgpu::Buffer,
    spare: [wgpu::Buffer; 3],
    capacity: u32,
    apic: bool,
    plan: Vec<Planned>,
    /// Particles the frame's batches add in all.
    pub planned_emitted: u64,
}

pub(crate) const BINDINGS: [Binding; 13] = {
    use Binding::{ReadOnly, ReadWrite, Uniform};
    [
        Uniform, ReadOnly, ReadOnly, ReadWrite, ReadWrite, ReadWrite, ReadWrite, ReadWrite,
        ReadWrite, ReadWrite, ReadWrite, ReadWrite, ReadOnly,
    ]
};

impl EmitState {
    /// Allocates the buffers for `scene` on the one chunk of `particles` (capacity
    /// `particles.capacity`), to be recorded with `kernels`. Refuses several chunks or more than
    /// [`MAX_REGIONS`] emitters or sinks.
    pub fn new(
        device: &wgpu::Device,
        kernels: std::sync::Arc<EmitKernels>,
        params: &wgpu::Buffer,
        scene: &Scene,
        particles: &ParticleBuffers,
    ) -> Result<Self, GpuError> {
        if scene.emitter.len() > MAX_REGIONS || scene.sink.len() > MAX_REGIONS {
            return Err(GpuError::Unsupported("more than 32 emitters or 32 sinks"));
        }
        let ([chunk], Some(spare)) = (particles.chunks.as_slice(), &particles.spare) else {
            return Err(GpuError::Unsupported(
                "emitters and sinks with particle buffers split into several chunks",
            ));
        };
        let capacity = chunk.count;
        let regions: Vec<RegionRow> = scene
            .sink
            .iter()
            .map(|s| region_row(&s.region, [0.0; 3]))
            .chain(
                scene
                    .emitter
                    .iter()
                    .map(|e| region_row(&e.region, e.velocity)),
            )
            .chain(std::iter::once(RegionRow::default()))
            .collect();
        let regions = crate::alloc::buffer_init(
            device,
            &wgpu::util::BufferInitDescriptor {
                label: Some("surge.emit_regions"),
                contents: bytemuck::cast_slice(&regions),
                usage: wgpu::BufferUsages::STORAGE,
            },
        );
        let step = plain_storage(device, "emit_step", std::mem::size_of::<StepRow>() as u64);
        let rows = plain_storage(
            device,
            "emit_rows",
            u64::from(MAX_SUBSTEPS_PER_FRAME) * std::mem::size_of::<StepRow>() as u64,
        );
        let cap = u64::from(capacity);
        let offsets = plain_storage(device, "emit_offsets", cap * 4);
        let block_sums = plain_storage(
            device,
            "emit_block_sums",
            (cap.div_ceil(u64::from(WORKGROUP_SIZE)) + 1) * 4,
        );
        let state = plain_storage(device, "emit_state", STATE_BYTES);
        let batch_room = batch_room(scene);
        let batch = plain_storage(device, "emit_batch", batch_room * 32);
        let bindings = vec![
            params.clone(),
            step,
            regions,
            chunk.positions.clone(),
            chunk.velocities.clone(),
            chunk.affine.clone(),
            spare.positions.clone(),
            spare.velocities.clone(),
            spare.affine.clone(),
            offsets,
            block_sums,
            state.clone(),
            batch,
        ];
        let group = kernels
            .flag_scan
            .bind(device, &bindings.iter().collect::<Vec<_>>());
        Ok(Self {
            kernels,
            bindings,
            group,
            rows,
            state,
            batch_room,
            params: params.clone(),
            positions: chunk.positions.clone(),
            velocities: chunk.velocities.clone(),
            affine: chunk.affine.clone(),
            spare: [
                spare.positions.clone(),
                spare.velocities.clone(),
                spare.affine.clone(),
            ],
            capacity,
            apic: scene.solver.transfer == surge_core::Transfer::Apic,
            plan: Vec::new(),
            planned_emitted: 0,
        })
    }

    /// Plans the `n` substeps from `start` to `end` (seconds: frame `frame`'s start and end, or
    /// one substep off the frame clock) with `live` particles at the start: the substep times as
    /// the CPU computes them, each substep's batch and activity masks, uploaded with `queue`;
    /// resets the `state` words. `frame` (0-based, the frame being computed less one) only names
    /// it in errors.
    #[allow(clippy::too_many_arguments)]
    pub fn plan_frame(
        &mut self,
        queue: &wgpu::Queue,
        scene: &Scene,
        frame: u32,
        (start, end): (f64, f64),
        n: u32,
        live: u32,
    ) -> Result<(), GpuError> {
        // As CpuSimulation::advance_frame: t0 accumulates dt, the last t1 is the frame's end.
        let mut time = start;
        let target = end;
        let dt = (target - time) / f64::from(n);
        let mut batch: Vec<[f32; 4]> = Vec::new();
        self.plan.clear();
        let mut bound = u64::from(live);
        for s in 0..n {
            let t1 = if s + 1 == n { target } else { time + dt };
            let mask = |w: &mut dyn Iterator<Item = bool>| {
                w.enumerate()
                    .fold(0u32, |m, (i, on)| if on { m | 1 << i } else { m })
            };
            let sink_mask = mask(
                &mut scene
                    .sink
                    .iter()
                    .map(|k| active_window(k.start, k.stop, time, t1).is_some()),
            );
            let emitter_mask = mask(
                &mut scene
                    .emitter
                    .iter()
                    .map(|e| active_window(e.start, e.stop, time, t1).is_some()),
            );
            let (x, v) = surge_core::emit::emit_all(scene, time, t1);
            let offset = (batch.len() / 2) as u32;
            for (x, v) in x.iter().zip(&v) {
                let w = |a: &Vec3| [a.x, a.y, a.z, 0.0];
                batch.push(w(x));
                batch.push(w(v));
            }
            self.plan.push(Planned {
                row: StepRow {
                    batch_offset: offset,
                    batch_len: x.len() as u32,
                    sink_mask,
                    emitter_mask,
                    substep: s,
                    capacity: self.capacity,
                    sinks: scene.sink.len() as u32,
                    emitters: scene.emitter.len() as u32,
                },
                bound: bound.min(u64::from(self.capacity)) as u32,
                t1,
            });
            bound += x.len() as u64;
            time += dt;
        }
        self.planned_emitted = (batch.len() / 2) as u64;
        let entries = (batch.len() / 2) as u64;
        if entries > self.batch_room {
            return Err(GpuError::Limit {
                what: "emission batch buffer",
                need: format!("{entries} particles emitted in frame {}", frame + 1),
                limit: format!("{} (the per-frame bound)", self.batch_room),
            });
        }
        if !batch.is_empty() {
            queue.write_buffer(&self.bindings[12], 0, bytemuck::cast_slice(&batch));
        }
        let rows: Vec<StepRow> = self.plan.iter().map(|p| p.row).collect();
        if !rows.is_empty() {
            queue.write_buffer(&self.rows, 0, bytemuck::cast_slice(&rows));
        }
        queue.write_buffer(&self.state, 0, bytemuck::cast_slice(&[live, 0, 0, 0]));
        Ok(())
    }

    /// Upper bound of the live count after the frame's batches (the frame start plus all of them,
    /// at most the capacity).
    pub fn frame_bound(&self, live: u32) -> u32 {
        (u64::from(live) + self.planned_emitted).min(u64::from(self.capacity)) as u32
    }

    /// The t1 (seconds) of substep `s` of the planned frame.
    pub fn substep_end(&self, s: u32) -> f64 {
        self.plan.get(s as usize).map_or(0.0, |p| p.t1)
    }

    /// The live count into the parameter block.
    fn copy_count(&self, encoder: &mut TimedEncoder<'_>) {
        let at = std::mem::offset_of!(GpuParams, particle_count) as u64;
        encoder.copy_buffer_to_buffer(&self.state, 0, &self.params, at, 4);
    }

    /// Records the end of substep `s` of the planned frame: sinks, emitters, nozzles, as active.
    pub fn record(&self, encoder: &mut impl Encoder, s: u32) {
        let Some(p) = self.plan.get(s as usize) else {
            return;
        };
        let encoder = &mut encoder.timed();
        let row = std::mem::size_of::<StepRow>() as u64;
        encoder.copy_buffer_to_buffer(&self.rows, u64::from(s) * row, &self.bindings[1], 0, row);
        if p.row.sink_mask != 0 && p.bound > 0 {
            self.kernels.flag_scan.record(encoder, &self.group, p.bound);
            self.kernels
                .scan_top
                .record(encoder, &self.group, WORKGROUP_SIZE);
            self.kernels.scatter.record(encoder, &self.group, p.bound);
            let bytes = u64::from(p.bound) * 16;
            encoder.copy_buffer_to_buffer(&self.spare[0], 0, &self.positions, 0, bytes);
            encoder.copy_buffer_to_buffer(&self.spare[1], 0, &self.velocities, 0, bytes);
            if self.apic {
                let stride = u64::from(self.capacity) * 16;
                for a in 0..3 {
                    encoder.copy_buffer_to_buffer(
                        &self.spare[2],
                        a * stride,
                        &self.affine,
                        a * stride,
                        bytes,
                    );
                }
            }
            self.copy_count(encoder);
        }
        if p.row.batch_len > 0 {
            self.kernels
                .append
                .record(encoder, &self.group, p.row.batch_len);
            // One thread: ComputeKernel::dispatch rounds up to one workgroup of the kernel's size.
            self.kernels.append_count.record(encoder, &self.group, 1);
            self.copy_count(encoder);
        }
        if p.row.emitter_mask != 0 {
            let bound = (u64::from(p.bound) + u64::from(p.row.batch_len))
                .min(u64::from(self.capacity)) as u32;
            self.kernels.nozzle.record(encoder, &self.group, bound);
        }
    }
}

/// Entries of the batch buffer (32 bytes each): room for one frame's batches. The emitted lattice
/// points of any window of one frame lie in the set its region sweeps in that time
/// (`Emitter::capacity_bound` with T = 1/fps).
pub(crate) fn batch_room(scene: &surge_core::Scene) -> u64 {
    let frame_time = 1.0 / scene.time.fps;
    let room: f64 = scene
        .emitter
        .iter()
        .map(|e| {
            let open = surge_core::emitter::Emitter {
                start: 0.0,
                stop: None,
                ..e.clone()
            };
            open.capacity_bound(
                scene.domain.cell_size,
                scene.solver.particles_per_cell,
                frame_time,
            )
        })
        .sum::<f64>()
        .ceil();
    (room.max(1.0) as u64).min(u64::from(u32::MAX))
}
