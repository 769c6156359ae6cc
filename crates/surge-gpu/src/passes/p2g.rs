//! Pass 3: particles to grid as a gather, one thread per face over the stable cell bins
//! (`shaders/p2g.wgsl`; CPU twin `surge_cpu::p2g::particles_to_grid`).

use crate::buffers::{FieldBuffers, ParticleBuffers, ScratchBuffers};
use crate::kernel::{Binding, ComputeKernel};
use crate::shader_source;

/// Pipelines of the P2G pass.
#[derive(Debug)]
pub struct P2gPass {
    kernel: ComputeKernel,
}

impl P2gPass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device) -> Self {
        let kernel = ComputeKernel::single(
            device,
            "p2g",
            shader_source!("p2g.wgsl"),
            &[
                Binding::Uniform,
                Binding::ReadOnly,
                Binding::ReadOnly,
                Binding::ReadOnly,
                Binding::ReadOnly,
                Binding::ReadOnly,
                Binding::ReadWrite,
                Binding::ReadWrite,
            ],
        );
        Self { kernel }
    }

    /// Binds params (`kernel`, `transfer`, counts), `particles.positions`, `.velocities`, `.affine`
    /// (read for APIC only; block stride is the buffer's capacity), the bins `scratch.cell_offset` and
    /// `particles.sorted` (as [`super::bin::BinPass`] leaves them), and writes `field.velocity` and
    /// `field.weight` (every face overwritten: nothing needs clearing first).
    pub fn bind(
        &self,
        device: &wgpu::Device,
        params: &wgpu::Buffer,
        particles: &ParticleBuffers,
        field: &FieldBuffers,
        scratch: &ScratchBuffers,
    ) -> wgpu::BindGroup {
        self.kernel.bind(
            device,
            &[
                params,
                &particles.positions,
                &particles.velocities,
                &particles.affine,
                &scratch.cell_offset,
                &particles.sorted,
                &field.velocity,
                &field.weight,
            ],
        )
    }

    /// Records the pass over all `faces` faces (u + v + w, `params.face_counts.w`).
    pub fn record(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        bind_group: &wgpu::BindGroup,
        faces: u32,
    ) {
        self.kernel.record(encoder, bind_group, faces);
    }
}
