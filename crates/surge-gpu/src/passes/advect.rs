//! Pass 1: advect particles by RK2 (midpoint) through the face velocities, trilinear, then clamp them
//! into the domain (`shaders/advect.wgsl`; CPU twin `surge_cpu::advect::advect_particles`).

use crate::buffers::{FieldBuffers, ParticleBuffers, ScratchBuffers};
use crate::kernel::{Binding, ComputeKernel};
use crate::shader_source;

/// Pipelines of the advection pass.
#[derive(Debug)]
pub struct AdvectPass {
    kernel: ComputeKernel,
}

impl AdvectPass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device) -> Self {
        let kernel = ComputeKernel::single(
            device,
            "advect",
            shader_source!("advect.wgsl"),
            &[
                Binding::Uniform,
                Binding::ReadOnly,
                Binding::ReadWrite,
                Binding::ReadWrite,
            ],
        );
        Self { kernel }
    }

    /// Binds params (Δt in `gravity_dt.w`, `particle_count`), the face velocities `field.velocity`
    /// (read), `particles.positions` (read-write, world metres) and `scratch.status` (NaN flag and
    /// first bad particle, `atomicOr`/`atomicMin`).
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
                &field.velocity,
                &particles.positions,
                &scratch.status,
            ],
        )
    }

    /// Records the pass over `particles` particles (`params.particle_count`).
    pub fn record(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        bind_group: &wgpu::BindGroup,
        particles: u32,
    ) {
        self.kernel.record(encoder, bind_group, particles);
    }
}
