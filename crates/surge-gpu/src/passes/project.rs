//! Pass 10: subtract the pressure gradient and mark known faces (`shaders/project.wgsl`; CPU twin
//! `surge_cpu::project::subtract_pressure_gradient`).

use crate::buffers::FieldBuffers;
use crate::kernel::{Binding, ComputeKernel};
use crate::shader_source;
use crate::timestamps::Encoder;

/// Bind group 0 of `project.wgsl`, in `@binding` order.
pub(crate) const BINDINGS: [Binding; 7] = [
    Binding::Uniform,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadOnly,
    Binding::ReadOnly,
];

/// An all-one face θ for `faces` faces (f32 per face): the cell-centre free surface's, with which
/// the projections' division by θ changes no bit.
pub fn unit_theta(device: &wgpu::Device, faces: usize) -> wgpu::Buffer {
    crate::alloc::constant_f32(device, "surge.face_theta_one", 1.0, faces)
}

/// An all-zero face jump for `faces` faces (f32 per face, Pa): no surface tension, with which the
/// projections' addition of the jump changes no bit.
pub fn zero_jump(device: &wgpu::Device, faces: usize) -> wgpu::Buffer {
    crate::alloc::constant_f32(device, "surge.face_jump_zero", 0.0, faces)
}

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
    /// `field.velocity` (read-write, m/s) and `field.valid` (written), with the cell-centre free
    /// surface (every face's θ 1 and no jump: bit for bit the update without either).
    pub fn bind(
        &self,
        device: &wgpu::Device,
        params: &wgpu::Buffer,
        field: &FieldBuffers,
    ) -> wgpu::BindGroup {
        let ones = unit_theta(device, (field.velocity.size() / 4) as usize);
        self.bind_ghost(device, params, field, &ones, None)
    }

    /// [`Self::bind`] with the ghost-fluid surface's per-face θ (`theta`, f32 per face, u then v
    /// then w; [`super::ghost::GhostBindings::theta`]): a face between a fluid and an air cell
    /// divides its pressure difference by θ; and with surface tension's per-face pressure at the
    /// surface (`jump`, [`super::tension`]'s `face_jump`, Pa), which the air side of such a face
    /// holds instead of 0 (`None`: no surface tension, an all-zero buffer).
    pub fn bind_ghost(
        &self,
        device: &wgpu::Device,
        params: &wgpu::Buffer,
        field: &FieldBuffers,
        theta: &wgpu::Buffer,
        jump: Option<&wgpu::Buffer>,
    ) -> wgpu::BindGroup {
        let zeros;
        let jump = match jump {
            Some(j) => j,
            None => {
                zeros = zero_jump(device, (theta.size() / 4) as usize);
                &zeros
            }
        };
        self.kernel.bind(
            device,
            &[
                params,
                &field.cell_type,
                &field.pressure,
                &field.velocity,
                &field.valid,
                theta,
                jump,
            ],
        )
    }

    /// Records the pass over `faces` faces (u + v + w). Every `valid` word is written: 1 on solid
    /// faces (velocity set to 0) and on faces next to a fluid cell (gradient subtracted), else 0.
    pub fn record(&self, encoder: &mut impl Encoder, bind_group: &wgpu::BindGroup, faces: u32) {
        self.kernel.record(encoder, bind_group, faces);
    }
}
