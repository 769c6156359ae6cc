//! Pass 3: particles to grid as a gather, one thread per face over the stable cell bins
//! (`shaders/p2g.wgsl`; CPU twin `surge_cpu::p2g::particles_to_grid`).
//!
//! With several particle chunks, chunk c's dispatch adds only its own particles to running sums
//! kept in `field.velocity` (Σw·v) and `field.weight` (Σw), and the last chunk divides; the sums
//! then run chunk by chunk rather than in the CPU's order (rounding differs, the terms do not).

use crate::buffers::{FieldBuffers, ParticleBuffers, ScratchBuffers};
use crate::kernel::{Binding, ChunkBindGroup, ComputeKernel};
use crate::shader_source;
use crate::timestamps::Encoder;

/// Bind group 0 of `p2g.wgsl`, in `@binding` order.
pub(crate) const BINDINGS: [Binding; 9] = [
    Binding::Uniform,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::Uniform,
];

/// Pipelines of the P2G pass.
#[derive(Debug)]
pub struct P2gPass {
    kernel: ComputeKernel,
}

impl P2gPass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device) -> Self {
        let kernel = ComputeKernel::single(device, "p2g", shader_source!("p2g.wgsl"), &BINDINGS);
        Self { kernel }
    }

    /// Binds, per chunk, params (`kernel`, `transfer`, counts), the chunk's `positions`,
    /// `velocities`, `affine` (read for APIC only; block stride is the chunk's count), the bins
    /// `scratch.cell_offset` and `particles.sorted` (as [`super::bin::BinPass`] leaves them),
    /// `field.velocity` and `field.weight` (every face overwritten by the first chunk's dispatch:
    /// nothing needs clearing first) and the chunk's `info`.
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
                &chunk.positions,
                &chunk.velocities,
                &chunk.affine,
                &scratch.cell_offset,
                &particles.sorted,
                &field.velocity,
                &field.weight,
                &chunk.info,
            ]
        })
    }

    /// Records the pass over all `faces` faces (u + v + w, `params.face_counts.w`), one dispatch
    /// per chunk in chunk order, each its own compute pass (the next chunk reads the running sums
    /// the previous one wrote). With one chunk: one dispatch, today's sums in the CPU's order.
    pub fn record(&self, encoder: &mut impl Encoder, groups: &[ChunkBindGroup], faces: u32) {
        for g in groups {
            self.kernel.record(encoder, &g.group, faces);
        }
    }
}
