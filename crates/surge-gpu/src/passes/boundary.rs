//! Pass 7: solid boundary condition V·n = 0 on the domain walls and on faces touching solid cells
//! (`shaders/boundary.wgsl`; CPU twin `surge_cpu::boundary::enforce_solid_boundary`).

use crate::buffers::FieldBuffers;
use crate::kernel::{Binding, ComputeKernel};
use crate::shader_source;
use crate::timestamps::Encoder;

/// Bind group 0 of `boundary.wgsl`, in `@binding` order.
pub(crate) const BINDINGS: [Binding; 3] = [Binding::Uniform, Binding::ReadOnly, Binding::ReadWrite];

/// Pipelines of the boundary pass.
#[derive(Debug)]
pub struct BoundaryPass {
    kernel: ComputeKernel,
}

impl BoundaryPass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device) -> Self {
        let kernel = ComputeKernel::single(
            device,
            "boundary",
            shader_source!("boundary.wgsl"),
            &BINDINGS,
        );
        Self { kernel }
    }

    /// Binds params, `field.cell_type` (read) and `field.velocity` (read-write).
    pub fn bind(
        &self,
        device: &wgpu::Device,
        params: &wgpu::Buffer,
        field: &FieldBuffers,
    ) -> wgpu::BindGroup {
        self.kernel
            .bind(device, &[params, &field.cell_type, &field.velocity])
    }

    /// Records the pass over `faces` faces (u + v + w): solid faces' velocities become 0, the
    /// others are untouched.
    pub fn record(&self, encoder: &mut impl Encoder, bind_group: &wgpu::BindGroup, faces: u32) {
        self.kernel.record(encoder, bind_group, faces);
    }
}
