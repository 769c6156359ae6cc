//! Pass 1: advect particles by RK2 (midpoint) through the face velocities, trilinear, then clamp them
//! into the domain (`shaders/advect.wgsl`; CPU twin `surge_cpu::advect::advect_particles`).

use crate::buffers::{FieldBuffers, ParticleBuffers, ScratchBuffers};
use crate::kernel::{Binding, ChunkBindGroup, ComputeKernel};
use crate::shader_source;
use crate::timestamps::Encoder;

/// Bind group 0 of `advect.wgsl`, in `@binding` order.
pub(crate) const BINDINGS: [Binding; 6] = [
    Binding::Uniform,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::Uniform,
    Binding::ReadOnly,
];

/// Pipelines of the advection pass.
#[derive(Debug)]
pub struct AdvectPass {
    kernel: ComputeKernel,
}

impl AdvectPass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device) -> Self {
        let kernel =
            ComputeKernel::single(device, "advect", shader_source!("advect.wgsl"), &BINDINGS);
        Self { kernel }
    }

    /// Binds, per chunk, params (Δt in `gravity_dt.w`), the face velocities `field.velocity`
    /// (read), the chunk's `positions` (read-write, world metres), `scratch.status` (NaN flag and
    /// first bad particle by original index, `atomicOr`/`atomicMin`), the chunk's `info` and
    /// `particles.ids` (slot → original index).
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
                &chunk.positions,
                &scratch.status,
                &chunk.info,
                &particles.ids,
            ]
        })
    }

    /// Records the pass over every chunk's particles, one dispatch per chunk.
    pub fn record(&self, encoder: &mut impl Encoder, groups: &[ChunkBindGroup]) {
        self.kernel.record_chunks(encoder, groups);
    }
}
