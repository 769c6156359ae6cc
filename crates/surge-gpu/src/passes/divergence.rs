//! Pass 8: the pressure right-hand side from the face divergence, and the largest divergence over
//! fluid cells after projection (`shaders/divergence.wgsl`; CPU twins
//! `surge_cpu::divergence::pressure_rhs` and `max_divergence`).

use surge_core::gpu::WORKGROUP_SIZE;

use crate::buffers::{FieldBuffers, ScratchBuffers};
use crate::kernel::{Binding, ComputeKernel};
use crate::timestamps::Encoder;
use crate::pass_module;

/// The one bind group layout of every entry point of `divergence.wgsl`, in `@binding` order:
/// params, face velocity, cell type, rhs, reduction partials, solver scalars.
pub(crate) const BINDINGS: [Binding; 6] = [
    Binding::Uniform,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
];

/// Pipelines of the divergence pass.
#[derive(Debug)]
pub struct DivergencePass {
    rhs: ComputeKernel,
    max_partial: ComputeKernel,
    max_final: ComputeKernel,
}

impl DivergencePass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device) -> Self {
        let module = pass_module!(device, "divergence");
        let kernel = |entry| ComputeKernel::new(device, &module, "divergence", entry, &BINDINGS);
        Self {
            rhs: kernel("rhs_main"),
            max_partial: kernel("max_partial"),
            max_final: kernel("max_final"),
        }
    }

    /// Binds params (Δt, ρ, Δx), `field.velocity` and `field.cell_type` (read), and
    /// `scratch.rhs`, `scratch.reduce_partials` and `scratch.scalars` (written). The three entry
    /// points share one layout (group-equivalent in WebGPU's terms), so one bind group serves them
    /// all.
    pub fn bind(
        &self,
        device: &wgpu::Device,
        params: &wgpu::Buffer,
        field: &FieldBuffers,
        scratch: &ScratchBuffers,
    ) -> wgpu::BindGroup {
        self.rhs.bind(
            device,
            &[
                params,
                &field.velocity,
                &field.cell_type,
                &scratch.rhs,
                &scratch.reduce_partials,
                &scratch.scalars,
            ],
        )
    }

    /// Records the right-hand side over `cells` cells: `scratch.rhs[c] = −(ρΔx/Δt)·Δx(∇·u)_c` for
    /// fluid cells, 0 elsewhere (f32, so the unit-Laplacian solve yields Pa). Every cell is written.
    pub fn record(&self, encoder: &mut impl Encoder, bind_group: &wgpu::BindGroup, cells: u32) {
        self.rhs.record(encoder, bind_group, cells);
    }

    /// Records the reduction max over fluid cells of |∇·u| (1/s) over `cells` cells into
    /// `scratch.scalars[SCALAR_MAX_DIVERGENCE]` as f32 bits (0 when no cell is fluid; NaN when
    /// any fluid cell's divergence is NaN). Uses `scratch.reduce_partials[..cells / 256]`; nothing
    /// needs clearing first. Exact and order-independent: a max over bit patterns.
    pub fn record_max_divergence(
        &self,
        encoder: &mut impl Encoder,
        bind_group: &wgpu::BindGroup,
        cells: u32,
    ) {
        if cells == 0 {
            return;
        }
        self.max_partial.record(encoder, bind_group, cells);
        // One workgroup folds the partials.
        self.max_final.record(encoder, bind_group, WORKGROUP_SIZE);
    }

    /// Records only the final fold of the max divergence (one workgroup): partials already in
    /// `scratch.reduce_partials` (the obstacles' weighted `max_partial`) into
    /// `scratch.scalars[SCALAR_MAX_DIVERGENCE]`.
    pub fn record_max_final(&self, encoder: &mut impl Encoder, bind_group: &wgpu::BindGroup) {
        self.max_final.record(encoder, bind_group, WORKGROUP_SIZE);
    }
}
