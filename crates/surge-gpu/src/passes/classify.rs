//! Pass 4: classify cells as fluid (non-empty bin) or air (`shaders/classify.wgsl`; CPU twin
//! `surge_cpu::classify::classify_cells`).

use crate::buffers::{FieldBuffers, ScratchBuffers};
use crate::kernel::{Binding, ComputeKernel};
use crate::shader_source;
use crate::timestamps::Encoder;

/// Bind group 0 of `classify.wgsl`, in `@binding` order.
pub(crate) const BINDINGS: [Binding; 3] = [Binding::Uniform, Binding::ReadOnly, Binding::ReadWrite];

/// Pipelines of the classify pass.
#[derive(Debug)]
pub struct ClassifyPass {
    kernel: ComputeKernel,
}

impl ClassifyPass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device) -> Self {
        let kernel = ComputeKernel::single(
            device,
            "classify",
            shader_source!("classify.wgsl"),
            &BINDINGS,
        );
        Self { kernel }
    }

    /// Binds params, `scratch.cell_count` (read: particles per cell, filled by binning) and
    /// `field.cell_type` (written).
    pub fn bind(
        &self,
        device: &wgpu::Device,
        params: &wgpu::Buffer,
        scratch: &ScratchBuffers,
        field: &FieldBuffers,
    ) -> wgpu::BindGroup {
        self.kernel
            .bind(device, &[params, &scratch.cell_count, &field.cell_type])
    }

    /// Records the pass over `cells` cells: every cell type is overwritten (AIR or FLUID).
    pub fn record(&self, encoder: &mut impl Encoder, bind_group: &wgpu::BindGroup, cells: u32) {
        self.kernel.record(encoder, bind_group, cells);
    }
}
