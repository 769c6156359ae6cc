//! The CFL speed: largest particle speed into the status block (`shaders/max_speed.wgsl`; CPU twin
//! `CpuSimulation::max_speed`). Also flags NaN/Inf velocities.

use crate::buffers::{ParticleBuffers, ScratchBuffers};
use crate::kernel::{Binding, ChunkBindGroup, ComputeKernel};
use crate::shader_source;
use crate::timestamps::Encoder;

/// Bind group 0 of `max_speed.wgsl`, in `@binding` order.
pub(crate) const BINDINGS: [Binding; 5] = [
    Binding::Uniform,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::Uniform,
    Binding::ReadOnly,
];

/// Pipeline of the max-speed reduction.
#[derive(Debug)]
pub struct MaxSpeedPass {
    kernel: ComputeKernel,
}

impl MaxSpeedPass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device) -> Self {
        let kernel = ComputeKernel::single(
            device,
            "max_speed",
            shader_source!("max_speed.wgsl"),
            &BINDINGS,
        );
        Self { kernel }
    }

    /// Binds, per chunk, params, the chunk's velocities, the status block (a bad particle by its
    /// original index), the chunk's `info` and `particles.ids`.
    pub fn bind(
        &self,
        device: &wgpu::Device,
        params: &wgpu::Buffer,
        particles: &ParticleBuffers,
        scratch: &ScratchBuffers,
    ) -> Vec<ChunkBindGroup> {
        self.kernel.bind_chunks(device, &particles.chunks, |chunk| {
            vec![
                params,
                &chunk.velocities,
                &scratch.status,
                &chunk.info,
                &particles.ids,
            ]
        })
    }

    /// Records the reduction over every chunk's particles, one dispatch per chunk (max is
    /// order-independent); `status[STATUS_MAX_SPEED]` must hold 0 (or a smaller speed's bits)
    /// before.
    pub fn record(&self, encoder: &mut impl Encoder, groups: &[ChunkBindGroup]) {
        self.kernel.record_chunks(encoder, groups);
    }
}
