//! Pass 6: gravity on every informed face (`shaders/gravity.wgsl`; CPU twin `surge_cpu::forces`).

use crate::kernel::{Binding, ComputeKernel};
use crate::shader_source;
use crate::timestamps::Encoder;

/// Bind group 0 of `gravity.wgsl`, in `@binding` order.
pub(crate) const BINDINGS: [Binding; 3] = [Binding::Uniform, Binding::ReadOnly, Binding::ReadWrite];

/// Pipelines of the gravity pass.
#[derive(Debug)]
pub struct GravityPass {
    kernel: ComputeKernel,
}

impl GravityPass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device) -> Self {
        let kernel =
            ComputeKernel::single(device, "gravity", shader_source!("gravity.wgsl"), &BINDINGS);
        Self { kernel }
    }

    /// Binds params, face weights (read) and face velocities (read-write).
    pub fn bind(
        &self,
        device: &wgpu::Device,
        params: &wgpu::Buffer,
        weight: &wgpu::Buffer,
        velocity: &wgpu::Buffer,
    ) -> wgpu::BindGroup {
        self.kernel.bind(device, &[params, weight, velocity])
    }

    /// Records the pass over `faces` faces.
    pub fn record(&self, encoder: &mut impl Encoder, bind_group: &wgpu::BindGroup, faces: u32) {
        self.kernel.record(encoder, bind_group, faces);
    }
}
