//! The CFL speed: largest particle speed into the status block (`shaders/max_speed.wgsl`; CPU twin
//! `CpuSimulation::max_speed`). Also flags NaN/Inf velocities.

use crate::buffers::{ParticleBuffers, ScratchBuffers};
use crate::kernel::{Binding, ComputeKernel};
use crate::shader_source;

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
            &[Binding::Uniform, Binding::ReadOnly, Binding::ReadWrite],
        );
        Self { kernel }
    }

    /// Binds params, particle velocities and the status block.
    pub fn bind(
        &self,
        device: &wgpu::Device,
        params: &wgpu::Buffer,
        particles: &ParticleBuffers,
        scratch: &ScratchBuffers,
    ) -> wgpu::BindGroup {
        self.kernel
            .bind(device, &[params, &particles.velocities, &scratch.status])
    }

    /// Records the reduction over `particles` particles; `status[STATUS_MAX_SPEED]` must hold 0
    /// (or a smaller speed's bits) before.
    pub fn record(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        bind_group: &wgpu::BindGroup,
        particles: u32,
    ) {
        self.kernel.record(encoder, bind_group, particles);
    }
}
