//! Pass 12: grid to particles, PIC / FLIP blend / APIC with the linear or quadratic kernel
//! (`shaders/g2p.wgsl`; CPU twin `surge_cpu::g2p::grid_to_particles`).

use crate::buffers::{FieldBuffers, ParticleBuffers, ScratchBuffers};
use crate::kernel::{Binding, ComputeKernel};
use crate::shader_source;

/// Pipelines of the G2P pass.
#[derive(Debug)]
pub struct G2pPass {
    kernel: ComputeKernel,
}

impl G2pPass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device) -> Self {
        let kernel = ComputeKernel::single(
            device,
            "g2p",
            shader_source!("g2p.wgsl"),
            &[
                Binding::Uniform,
                Binding::ReadOnly,
                Binding::ReadOnly,
                Binding::ReadOnly,
                Binding::ReadWrite,
                Binding::ReadWrite,
                Binding::ReadWrite,
            ],
        );
        Self { kernel }
    }

    /// Binds params (`kernel`, `transfer`, `flip_ratio`, `particle_count`), `field.velocity` and
    /// `field.velocity_old` (read), `particles.positions` (read), `particles.velocities` (read-write:
    /// FLIP reads the old value), `particles.affine` (written for APIC only; block stride is the
    /// buffer's capacity) and `scratch.status` (NaN flag and first bad particle).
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
                &field.velocity_old,
                &particles.positions,
                &particles.velocities,
                &particles.affine,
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
