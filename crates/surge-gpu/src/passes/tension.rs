//! Surface tension on the GPU (`shaders/tension_curvature.wgsl`, `shaders/tension_faces.wgsl`;
//! CPU twin `surge_cpu::tension`, where the method and its constants are explained).
//!
//! Recorded right after the ghost-fluid surface's θ (`super::ghost`), before the pressure solve:
//! `indicator` (one dispatch per particle chunk) and `curvature` give σκ at the fluid cells of the
//! surface band, [`surge_core::surface::TENSION_SMOOTHING_PASSES`] `smooth_jump` dispatches average it
//! over the band (ping-pong between two buffers), `faces` gives each
//! fluid–air face the liquid's pressure p_Γ at the surface, and `rhs` adds its share to the
//! pressure right-hand side, weighted by the face open fractions as the ghost-fluid weights are
//! (the obstacles', all 1 without obstacles; twin `surge_cpu::tension::add_jump`). The projection
//! reads p_Γ per face ([`super::project::ProjectPass::bind_ghost`], with obstacles
//! [`super::solid::SolidGridPass::bind`]).

use crate::buffers::{FieldBuffers, ParticleBuffers, ScratchBuffers};
use crate::kernel::{Binding, ChunkBindGroup, ComputeKernel};
use crate::timestamps::Encoder;

/// Bind group 0 of `tension_curvature.wgsl`, in `@binding` order.
pub(crate) const CURVATURE_BINDINGS: [Binding; 10] = [
    Binding::Uniform,
    Binding::Uniform,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::Uniform,
    Binding::ReadWrite,
    Binding::ReadOnly,
    Binding::ReadWrite,
];

/// Bind group 0 of `tension_faces.wgsl`, in `@binding` order.
pub(crate) const FACE_BINDINGS: [Binding; 8] = [
    Binding::Uniform,
    Binding::Uniform,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadOnly,
];

/// Pipelines of surface tension.
#[derive(Debug)]
pub struct TensionPass {
    indicator: ComputeKernel,
    curvature: ComputeKernel,
    smooth: ComputeKernel,
    faces: ComputeKernel,
    rhs: ComputeKernel,
}

impl TensionPass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device) -> Self {
        let curvature = crate::pass_module!(device, "tension_curvature");
        let faces = crate::pass_module!(device, "tension_faces");
        let kernel = |module, entry| {
            ComputeKernel::new(
                device,
                module,
                "tension_curvature",
                entry,
                &CURVATURE_BINDINGS,
            )
        };
        Self {
            indicator: kernel(&curvature, "indicator_main"),
            curvature: kernel(&curvature, "curvature"),
            smooth: kernel(&curvature, "smooth_jump"),
            faces: ComputeKernel::new(device, &faces, "tension_faces", "faces", &FACE_BINDINGS),
            rhs: ComputeKernel::new(device, &faces, "tension_faces", "rhs_main", &FACE_BINDINGS),
        }
    }
}

/// A simulation's surface tension: the shared pipelines, its buffers and bind groups.
#[derive(Debug)]
pub(crate) struct TensionRun {
    pass: std::sync::Arc<TensionPass>,
    /// `array<f32>` per face: the liquid's pressure p_Γ at the surface across each fluid–air
    /// face, Pa (0 elsewhere), which the projection adds to the air side.
    pub face_jump: wgpu::Buffer,
    /// `array<f32>` per cell: the smoothed jump σκ at the band's fluid cells, Pa (the buffer the
    /// last smoothing pass writes; the bind groups hold it).
    _jump: wgpu::Buffer,
    /// The other jump buffer of the ping-pong, the indicator and the uniform block (the bind
    /// groups hold them; kept for clarity of ownership).
    _spare: wgpu::Buffer,
    _indicator: wgpu::Buffer,
    _uniform: wgpu::Buffer,
    /// Per chunk: the indicator's bind groups.
    chunk_groups: Vec<ChunkBindGroup>,
    /// First chunk, reading `spare` and writing `jump`; and reading `jump`, writing `spare`.
    to_jump: wgpu::BindGroup,
    to_spare: wgpu::BindGroup,
    face_group: wgpu::BindGroup,
    cells: u32,
    faces: u32,
}

/// The uniform block of both files: (h m, σ N/m, κ_max 1/m, 0), as the CPU twin computes them
/// from the constants both share (`surge_core::surface`).
fn uniform_values(dx: f32, sigma: f64) -> [f32; 4] {
    use surge_core::surface::{TENSION_KERNEL_CELLS, TENSION_MAX_CURVATURE_CELLS};
    [
        TENSION_KERNEL_CELLS * dx,
        sigma as f32,
        TENSION_MAX_CURVATURE_CELLS / dx,
        0.0,
    ]
}

impl TensionRun {
    /// Creates and binds the pass for a grid of `cells` cells and `faces` faces of cell size `dx`
    /// m with surface tension `sigma` (N/m): the chunks' positions and the bins
    /// (`scratch.cell_offset`, `particles.sorted`) as the bin pass leaves them, the ghost-fluid
    /// surface's per-face `theta` and the face open fractions `open` its weights start from
    /// ([`super::ghost::GhostRun::open`]: the obstacles', else all 1), and `scratch.rhs`, which
    /// the pass adds to.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        device: &wgpu::Device,
        pass: std::sync::Arc<TensionPass>,
        params: &wgpu::Buffer,
        (dx, sigma): (f32, f64),
        particles: &ParticleBuffers,
        field: &FieldBuffers,
        scratch: &ScratchBuffers,
        (theta, open): (&wgpu::Buffer, &wgpu::Buffer),
        (cells, faces): (u32, u32),
    ) -> Self {
        let storage = |name: &str, words: u32| {
            crate::alloc::buffer(
                device,
                &wgpu::BufferDescriptor {
                    label: Some(name),
                    size: (u64::from(words) * 4).max(16).next_multiple_of(16),
                    usage: wgpu::BufferUsages::STORAGE
                        | wgpu::BufferUsages::COPY_SRC
                        | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                },
            )
        };
        let indicator = storage("surge.tension_indicator", cells);
        let (a, b) = (
            storage("surge.tension_jump_a", cells),
            storage("surge.tension_jump_b", cells),
        );
        let face_jump = storage("surge.tension_face_jump", faces);
        let uniform = crate::alloc::buffer_init(
            device,
            &wgpu::util::BufferInitDescriptor {
                label: Some("surge.tension"),
                contents: bytemuck::cast_slice(&uniform_values(dx, sigma)),
                usage: wgpu::BufferUsages::UNIFORM,
            },
        );
        let (jump, spare) = (a, b);
        // The indicator writes only `indicator`; its per-chunk groups bind the jump buffers as
        // `to_jump` does.
        let chunk_groups = pass.indicator.bind_chunks(device, &particles.chunks, |chunk| {
            vec![
                params,
                &uniform,
                &field.cell_type,
                &chunk.positions,
                &scratch.cell_offset,
                &particles.sorted,
                &chunk.info,
                &indicator,
                &spare,
                &jump,
            ]
        });
        let chunk0 = &particles.chunks[0];
        let group = |src: &wgpu::Buffer, dst: &wgpu::Buffer| {
            pass.curvature.bind(
                device,
                &[
                    params,
                    &uniform,
                    &field.cell_type,
                    &chunk0.positions,
                    &scratch.cell_offset,
                    &particles.sorted,
                    &chunk0.info,
                    &indicator,
                    src,
                    dst,
                ],
            )
        };
        let to_jump = group(&spare, &jump);
        let to_spare = group(&jump, &spare);
        let face_group = pass.faces.bind(
            device,
            &[
                params,
                &uniform,
                &field.cell_type,
                &jump,
                theta,
                &face_jump,
                &scratch.rhs,
                open,
            ],
        );
        Self {
            pass,
            face_jump,
            _jump: jump,
            _spare: spare,
            _indicator: indicator,
            _uniform: uniform,
            chunk_groups,
            to_jump,
            to_spare,
            face_group,
            cells,
            faces,
        }
    }

    /// Records the pass (module docs). Reads the cell types, the bins and θ of this substep and
    /// the right-hand side the divergence wrote; writes its own buffers and adds to the
    /// right-hand side.
    pub fn record(&self, encoder: &mut impl Encoder) {
        let p = &self.pass;
        for g in &self.chunk_groups {
            p.indicator.record(encoder, &g.group, self.cells);
        }
        let passes = surge_core::surface::TENSION_SMOOTHING_PASSES;
        // The curvature writes the buffer that leaves the last pass's result in `jump`.
        let first = if passes.is_multiple_of(2) {
            &self.to_jump
        } else {
            &self.to_spare
        };
        p.curvature.record(encoder, first, self.cells);
        for n in 0..passes {
            // Pass n reads what the previous wrote; the last writes `jump`.
            let group = if (passes - n) % 2 == 1 {
                &self.to_jump
            } else {
                &self.to_spare
            };
            p.smooth.record(encoder, group, self.cells);
        }
        p.faces.record(encoder, &self.face_group, self.faces);
        p.rhs.record(encoder, &self.face_group, self.cells);
    }

}
