//! Pass 12: grid to particles, PIC / FLIP blend / APIC with the linear or quadratic kernel
//! (`shaders/g2p.wgsl`; CPU twin `surge_cpu::g2p::grid_to_particles`).

use crate::buffers::{FieldBuffers, ParticleBuffers, ScratchBuffers};
use crate::kernel::{Binding, ChunkBindGroup, ComputeKernel};
use crate::shader_source;
use crate::timestamps::Encoder;

/// Bind group 0 of `g2p.wgsl`, in `@binding` order.
pub(crate) const BINDINGS: [Binding; 9] = [
    Binding::Uniform,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::Uniform,
    Binding::ReadOnly,
];

/// Pipelines of the G2P pass.
#[derive(Debug)]
pub struct G2pPass {
    kernel: ComputeKernel,
}

impl G2pPass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device) -> Self {
        let kernel = ComputeKernel::single(device, "g2p", shader_source!("g2p.wgsl"), &BINDINGS);
        Self { kernel }
    }

    /// Binds, per chunk, params (`kernel`, `transfer`, `flip_ratio`), `field.velocity` and
    /// `field.velocity_old` (read), the chunk's `positions` (read), `velocities` (read-write: FLIP
    /// reads the old value) and `affine` (written for APIC only; block stride is the chunk's
    /// count), `scratch.status` (NaN flag and first bad particle by original index), the chunk's
    /// `info` and `particles.ids` (slot → original index).
    pub fn bind(
        &self,
        device: &wgpu::Device,
        params: &wgpu::Buffer,
        particles: &ParticleBuffers,
        field: &FieldBuffers,
        scratch: &ScratchBuffers,
    ) -> Vec<ChunkBindGroup> {
        self.kernel.bind_chunks(device, &particles.chunks, |chunk| {
            vec![
                params,
                &field.velocity,
                &field.velocity_old,
                &chunk.positions,
                &chunk.velocities,
                &chunk.affine,
                &scratch.status,
                &chunk.info,
                &particles.ids,
            ]
        })
    }

    /// The pass with the test-only fault hook compiled in (`FAULT_HOOK` of `g2p.wgsl`, see
    /// `sim/checks.rs`); it takes the bind groups of [`Self::bind`]. The normal pass leaves the hook
    /// out, so G2P reads no fault words in a real run.
    pub fn with_fault_hook(&self, device: &wgpu::Device) -> ComputeKernel {
        let module = crate::pass_module!(device, "g2p");
        self.kernel
            .variant(device, &module, "main", &[("FAULT_HOOK", 1.0)])
    }

    /// Records the pass over every chunk's particles, one dispatch per chunk.
    pub fn record(&self, encoder: &mut impl Encoder, groups: &[ChunkBindGroup]) {
        self.kernel.record_chunks(encoder, groups);
    }
}
