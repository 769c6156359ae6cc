//! Pass 10: subtract the pressure gradient and mark known faces (`shaders/project.wgsl`; CPU twin
//! `surge_cpu::project::subtract_pressure_gradient`).

use crate::buffers::FieldBuffers;
use crate::kernel::{Binding, ComputeKernel};
use crate::shader_source;
use crate::timestamps::Encoder;

/// Bind group 0 of `project.wgsl`, in `@binding` order.
pub(crate) const BINDINGS: [Binding; 5] = [
    Binding::Uniform,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::ReadWrite,
];

/// Pipelines of the projection update.
#[derive(Debug)]
pub struct ProjectPass {
    kernel: ComputeKernel,
}

impl ProjectPass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device) -> Self {
        let kernel =
            ComputeKernel::single(device, "project", shader_source!("project.wgsl"), &BINDINGS);
        Self { kernel }
    }

    /// Binds params (Δt, ρ, Δx), `field.cell_type` and `field.pressure` (read, Pa), and
    /// `field.velocity` (read-write, m/s) and `field.valid` (written).
    pub fn bind(
        &self,
        device: &wgpu::Device,
        params: &wgpu::Buffer,
        field: &FieldBuffers,
    ) -> wgpu::BindGroup {
        self.kernel.bind(
            device,
            &[
                params,
                &field.cell_type,
                &field.pressure,
                &field.velocity,
                &field.valid,
            ],
        )
    }

    /// Records the pass over `faces` faces (u + v + w). Every `valid` word is written: 1 on solid
    /// faces (velocity set to 0) and on faces next to a fluid cell (gradient subtracted), else 0.
    pub fn record(&self, encoder: &mut impl Encoder, bind_group: &wgpu::BindGroup, faces: u32) {
        self.kernel.record(encoder, bind_group, faces);
    }
}
