//! Pass 12b: the volume (density) correction, recorded just before G2P (`shaders/volume.wgsl`; CPU twin
//! `surge_cpu::volume::correct_volume`): the density right-hand side, a second solve of the
//! substep's pressure system (the pressure pass itself, on `scratch.rhs` and `field.pressure`), the
//! particle displacement down the solution's gradient. The substep's pressure (the next solve's
//! warm start) and solver report are saved before and restored after, so the rest of the step
//! sees them as if the pass had not run.

use crate::buffers::{FieldBuffers, ParticleBuffers, ScratchBuffers};
use crate::kernel::{Binding, ChunkBindGroup, ComputeKernel};
use crate::passes::pressure::{PressureBindings, PressurePass};
use crate::timestamps::Encoder;
use crate::pass_module;

/// The one bind group layout of both entry points, in `@binding` order: params, the pass's own
/// block, cell counts, cell types, rhs, pressure (q), the chunk's positions, the chunk's info, the
/// obstacles' node distances.
pub(crate) const BINDINGS: [Binding; 9] = [
    Binding::Uniform,
    Binding::Uniform,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::Uniform,
    Binding::ReadOnly,
];

/// Bytes of the solver report words (`scratch.scalars[0..4]`) the pass saves and restores.
const REPORT_BYTES: u64 = 16;

/// The pass's pipelines: what simulations on one device share ([`crate::Pipelines`]).
#[derive(Debug)]
pub struct VolumeKernels {
    rhs: ComputeKernel,
    displace: ComputeKernel,
}

impl VolumeKernels {
    /// Compiles the pass's two entry points.
    pub fn new(device: &wgpu::Device) -> Self {
        let module = pass_module!(device, "volume");
        let kernel = |entry| ComputeKernel::new(device, &module, "volume", entry, &BINDINGS);
        Self {
            rhs: kernel("rhs_main"),
            displace: kernel("displace"),
        }
    }
}

/// The pass of one simulation: the shared pipelines, its bind groups and the buffers it saves
/// into.
#[derive(Debug)]
pub struct VolumePass {
    kernels: std::sync::Arc<VolumeKernels>,
    /// One per particle chunk (`rhs_main` uses the first).
    groups: Vec<ChunkBindGroup>,
    /// The substep's pressure while q occupies `field.pressure`.
    saved_pressure: wgpu::Buffer,
    /// The substep's solver report words while the second solve writes its own.
    saved_report: wgpu::Buffer,
    pressure_bytes: u64,
}

impl VolumePass {
    /// Binds the pass on `kernels`: params (Δx, particle count), κ and the rest count
    /// (`kappa`, `particles_per_cell`), `scratch.cell_count` (binning's counts), `field.cell_type`,
    /// `scratch.rhs` (written), `field.pressure` (read: q), every chunk's positions (moved) and
    /// `node_phi`, the obstacles' node distances (`None` without obstacles).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        device: &wgpu::Device,
        kernels: std::sync::Arc<VolumeKernels>,
        params: &wgpu::Buffer,
        [kappa, particles_per_cell]: [f64; 2],
        particles: &ParticleBuffers,
        field: &FieldBuffers,
        scratch: &ScratchBuffers,
        node_phi: Option<&wgpu::Buffer>,
    ) -> Self {
        let block = surge_core::gpu::VolumeParams {
            kappa: kappa as f32,
            particles_per_cell: particles_per_cell as u32,
            has_solids: u32::from(node_phi.is_some()),
            reserved: 0,
        };
        let uniform = crate::alloc::buffer_init(
            device,
            &wgpu::util::BufferInitDescriptor {
                label: Some("surge.volume"),
                contents: bytemuck::bytes_of(&block),
                usage: wgpu::BufferUsages::UNIFORM,
            },
        );
        // Without obstacles `node_phi` is never read: any buffer fills the slot.
        let node_phi = node_phi.unwrap_or(&field.weight);
        let groups = kernels
            .displace
            .bind_chunks(device, &particles.chunks, |chunk| {
                vec![
                    params,
                    &uniform,
                    &scratch.cell_count,
                    &field.cell_type,
                    &scratch.rhs,
                    &field.pressure,
                    &chunk.positions,
                    &chunk.info,
                    node_phi,
                ]
            });
        let pressure_bytes = field.pressure.size();
        let buffer = |label: &str, size| {
            crate::alloc::buffer(
                device,
                &wgpu::BufferDescriptor {
                    label: Some(label),
                    size,
                    usage: wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                },
            )
        };
        Self {
            kernels,
            groups,
            saved_pressure: buffer("surge.volume.saved_pressure", pressure_bytes),
            saved_report: buffer("surge.volume.saved_report", REPORT_BYTES),
            pressure_bytes,
        }
    }

    /// Records the pass over `cells` cells: saves `field.pressure` and the report words of
    /// `scratch.scalars`, writes the density right-hand side into `scratch.rhs`, solves from q = 0
    /// with `pressure` (`iterations` recorded, as the substep's own solve), moves the particles,
    /// and restores what it saved.
    #[allow(clippy::too_many_arguments)]
    pub fn record(
        &self,
        encoder: &mut impl Encoder,
        pressure: &PressurePass,
        bindings: &PressureBindings,
        field: &FieldBuffers,
        scratch: &ScratchBuffers,
        iterations: u32,
        cells: u32,
    ) {
        let encoder = &mut encoder.timed();
        let Some(first) = self.groups.first() else {
            return;
        };
        encoder.copy_buffer_to_buffer(
            &field.pressure,
            0,
            &self.saved_pressure,
            0,
            self.pressure_bytes,
        );
        encoder.copy_buffer_to_buffer(&scratch.scalars, 0, &self.saved_report, 0, REPORT_BYTES);
        self.kernels.rhs.record(encoder, &first.group, cells);
        encoder.clear_buffer(&field.pressure, 0, None);
        pressure.record(encoder, bindings, iterations, cells);
        self.kernels.displace.record_chunks(encoder, &self.groups);
        encoder.copy_buffer_to_buffer(
            &self.saved_pressure,
            0,
            &field.pressure,
            0,
            self.pressure_bytes,
        );
        encoder.copy_buffer_to_buffer(&self.saved_report, 0, &scratch.scalars, 0, REPORT_BYTES);
    }
}
