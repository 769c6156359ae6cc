//! The ghost-fluid free surface on the GPU (`shaders/ghost_phi.wgsl`, `shaders/ghost_faces.wgsl`;
//! CPU twin `surge_cpu::ghost`, where the method, the level set and its constants are explained).
//!
//! Three kernels after the divergence, before the pressure solve: `accumulate` (one dispatch per
//! particle chunk) and `finish` give the level set φ at the cell centres, `faces` gives every
//! face's θ (1 except between a fluid and an air cell) and its pressure weight `open/θ`. The
//! pressure pass is bound to those weights ([`super::pressure::PressurePass::bind_weighted`]),
//! so every solver and every residual check solves the ghost-fluid system without a change of
//! its own, and the projection to θ ([`super::project::ProjectPass::bind_ghost`], or with
//! obstacles the grid passes' projection, [`super::solid::SolidGridPass::bind`]). With obstacles
//! `open` is their face open fractions (twin: `surge_cpu::ghost::add_ghost_diagonal` with
//! `SolidField::open`), so a fluid–air face that a solid half closes weighs `open/θ`. MGPCG's
//! multigrid hierarchy is built from the cell types; a fourth kernel, `mg_diag`, run by the solve's
//! setup right after the fine matrix ([`GhostPass::fine_hook`]), adds the ghost-fluid diagonal to
//! it (in units of 1/1024), so the V-cycle and its Galerkin coarse levels see the ghost-fluid
//! operator, as the CPU's hierarchy built from the ghost-fluid matrix does.

use crate::buffers::{FieldBuffers, ParticleBuffers, ScratchBuffers};
use crate::kernel::{Binding, ChunkBindGroup, ComputeKernel};
use crate::timestamps::Encoder;

/// Bind group 0 of `ghost_phi.wgsl` (`accumulate`, `finish`), in `@binding` order.
pub(crate) const PHI_BINDINGS: [Binding; 10] = [
    Binding::Uniform,
    Binding::Uniform,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::Uniform,
    Binding::ReadWrite,
    Binding::ReadOnly,
];

/// Bind group 0 of `ghost_faces.wgsl`, in `@binding` order.
pub(crate) const FACE_BINDINGS: [Binding; 8] = [
    Binding::Uniform,
    Binding::Uniform,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
];

/// Pipelines of the ghost-fluid surface.
#[derive(Debug)]
pub struct GhostPass {
    accumulate: ComputeKernel,
    finish: ComputeKernel,
    faces: ComputeKernel,
    mg_diag: std::sync::Arc<ComputeKernel>,
}

/// The ghost-fluid surface's buffers and bind groups for one simulation.
#[derive(Debug)]
pub struct GhostBindings {
    /// `array<f32>` per cell: the level set φ at the cell centres, m.
    pub phi: wgpu::Buffer,
    /// `array<vec4<f32>>` per cell: the running sums (Σw·(x_p − x), Σw) of `accumulate` (x the
    /// cell centre).
    pub acc: wgpu::Buffer,
    /// `array<f32>` per face (u, v, w): the pressure solve's face weights, `open/θ`.
    pub weight: wgpu::Buffer,
    /// `array<f32>` per face: θ (1 except between a fluid and an air cell).
    pub theta: wgpu::Buffer,
    uniform: wgpu::Buffer,
    phi_groups: Vec<ChunkBindGroup>,
    face_group: wgpu::BindGroup,
}

impl GhostPass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device) -> Self {
        let phi = crate::pass_module!(device, "ghost_phi");
        let faces = crate::pass_module!(device, "ghost_faces");
        Self {
            accumulate: ComputeKernel::new(device, &phi, "ghost_phi", "accumulate", &PHI_BINDINGS),
            finish: ComputeKernel::new(device, &phi, "ghost_phi", "finish", &PHI_BINDINGS),
            faces: ComputeKernel::new(device, &faces, "ghost_faces", "main", &FACE_BINDINGS),
            mg_diag: std::sync::Arc::new(ComputeKernel::new(
                device,
                &faces,
                "ghost_faces",
                "mg_diag",
                &FACE_BINDINGS,
            )),
        }
    }

    /// Creates the pass's buffers (`cells` cells, `faces` faces) and binds: params, the level
    /// set's radii `radius` r and `kernel_radius` R (m, `surge_cpu::ghost::radii`),
    /// `field.cell_type`, per chunk its `positions` and `info`, the bins `scratch.cell_offset` and
    /// `particles.sorted` (as the bin pass leaves them), `open`, the face open fractions the
    /// weights start from (all 1 without obstacles), and the obstacles' node distances
    /// `node_phi` (`SolidBuffers::node_phi`, `None` without obstacles) with gravity's unit
    /// direction `down` (zero without gravity), across which the level set mirrors the particles
    /// beside a solid (`surge_cpu::ghost::cell_phi_with_solids`).
    #[allow(clippy::too_many_arguments)]
    pub fn bind(
        &self,
        device: &wgpu::Device,
        params: &wgpu::Buffer,
        (radius, kernel_radius): (f32, f32),
        particles: &ParticleBuffers,
        field: &FieldBuffers,
        scratch: &ScratchBuffers,
        open: &wgpu::Buffer,
        (node_phi, down): (Option<&wgpu::Buffer>, [f32; 3]),
        (cells, faces): (u64, u64),
    ) -> GhostBindings {
        let storage = |name: &str, bytes: u64| {
            crate::alloc::buffer(
                device,
                &wgpu::BufferDescriptor {
                    label: Some(name),
                    size: bytes.max(16).next_multiple_of(16),
                    usage: wgpu::BufferUsages::STORAGE
                        | wgpu::BufferUsages::COPY_SRC
                        | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                },
            )
        };
        let phi = storage("surge.ghost_phi", cells * 4);
        let acc = storage("surge.ghost_acc", cells * 16);
        let weight = storage("surge.ghost_weight", faces * 4);
        let theta = storage("surge.ghost_theta", faces * 4);
        // (r, R, θ_min, has_solids) and (down, the mirror's level part); `ghost_faces.wgsl` reads
        // the first four only.
        let values: [u32; 8] = [
            radius.to_bits(),
            kernel_radius.to_bits(),
            surge_core::surface::GHOST_THETA_MIN.to_bits(),
            u32::from(node_phi.is_some()),
            down[0].to_bits(),
            down[1].to_bits(),
            down[2].to_bits(),
            surge_core::surface::GHOST_LEVEL_PART.to_bits(),
        ];
        // Without obstacles `node_phi` is never read: any buffer that no other binding of the
        // group writes fills the slot.
        let node_phi = node_phi.unwrap_or(&field.weight);
        let uniform = crate::alloc::buffer_init(
            device,
            &wgpu::util::BufferInitDescriptor {
                label: Some("surge.ghost"),
                contents: bytemuck::cast_slice(&values),
                usage: wgpu::BufferUsages::UNIFORM,
            },
        );
        let phi_groups = self.accumulate.bind_chunks(device, &particles.chunks, |chunk| {
            vec![
                params,
                &uniform,
                &field.cell_type,
                &chunk.positions,
                &scratch.cell_offset,
                &particles.sorted,
                &acc,
                &chunk.info,
                &phi,
                node_phi,
            ]
        });
        let face_group = self.faces.bind(
            device,
            &[
                params,
                &uniform,
                &field.cell_type,
                &phi,
                open,
                &weight,
                &theta,
                &scratch.multigrid.fine_matrix,
            ],
        );
        GhostBindings {
            phi,
            acc,
            weight,
            theta,
            uniform,
            phi_groups,
            face_group,
        }
    }

    /// Records the level set (one `accumulate` dispatch per chunk, in chunk order, then
    /// `finish`) and the face pass, over `cells` cells and `faces` faces. Reads the cell types
    /// and the bins of this substep; writes `phi`, `acc`, `weight` and `theta` only.
    pub fn record(
        &self,
        encoder: &mut impl Encoder,
        bindings: &GhostBindings,
        cells: u32,
        faces: u32,
    ) {
        for g in &bindings.phi_groups {
            self.accumulate.record(encoder, &g.group, cells);
        }
        if let Some(g) = bindings.phi_groups.first() {
            self.finish.record(encoder, &g.group, cells);
        }
        self.faces.record(encoder, &bindings.face_group, faces);
    }
}

impl GhostBindings {
    /// The uniform block the kernels read: (r, R, θ_min, has_solids) and (ĝ, 0), ĝ gravity's unit
    /// direction.
    pub fn uniform(&self) -> &wgpu::Buffer {
        &self.uniform
    }
}

impl GhostPass {
    /// The hook MGPCG's setup runs after building its fine matrix
    /// ([`super::pressure::PressureBindings::set_fine_hook`]): `mg_diag` adds the ghost-fluid
    /// diagonal to the packed fine rows of `scratch.multigrid.fine_matrix`, so that the V-cycle
    /// smooths and coarsens the ghost-fluid operator rather than the first-order one.
    pub fn fine_hook(&self, bindings: &GhostBindings) -> super::pressure::FineHook {
        super::pressure::FineHook {
            kernel: self.mg_diag.clone(),
            group: bindings.face_group.clone(),
        }
    }
}

/// A simulation's ghost-fluid surface: the shared pipelines, its buffers and bind groups, and
/// the face open fractions its weights start from (the obstacles' where the scene has any, else
/// all 1).
#[derive(Debug)]
pub(crate) struct GhostRun {
    pass: std::sync::Arc<GhostPass>,
    /// The buffers the pressure and projection passes bind.
    pub bindings: GhostBindings,
    /// `array<f32>` per face: the open fractions the weights start from, which surface tension's
    /// right-hand side also weighs its jumps with (the obstacles' buffer, or an all-one one).
    pub open: wgpu::Buffer,
    cells: u32,
    faces: u32,
}

impl GhostRun {
    /// Creates and binds the pass for a grid of `cells` cells and `faces` faces seeded with
    /// `particles_per_cell` particles of cell size `dx` m. `open` holds the obstacles' face open
    /// fractions (`SolidBuffers::open`, which the solid pass keeps current every substep), `None`
    /// without obstacles (every face open: an all-one buffer is made); `solids` their node
    /// distances (`SolidBuffers::node_phi`, also kept current by the solid pass; `None` without
    /// obstacles) and gravity's unit direction (see [`GhostPass::bind`]).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        device: &wgpu::Device,
        pass: std::sync::Arc<GhostPass>,
        params: &wgpu::Buffer,
        (dx, particles_per_cell): (f32, u32),
        particles: &ParticleBuffers,
        field: &FieldBuffers,
        scratch: &ScratchBuffers,
        open: Option<&wgpu::Buffer>,
        solids: (Option<&wgpu::Buffer>, [f32; 3]),
        (cells, faces): (u32, u32),
    ) -> Self {
        let open = match open {
            Some(o) => o.clone(),
            None => crate::alloc::constant_f32(device, "surge.face_open_all", 1.0, faces as usize),
        };
        let bindings = pass.bind(
            device,
            params,
            surge_core::surface::ghost_radii(dx, particles_per_cell),
            particles,
            field,
            scratch,
            &open,
            solids,
            (u64::from(cells), u64::from(faces)),
        );
        Self {
            pass,
            bindings,
            open,
            cells,
            faces,
        }
    }

    /// MGPCG's fine-matrix hook for these bindings ([`GhostPass::fine_hook`]).
    pub fn fine_hook(&self) -> super::pressure::FineHook {
        self.pass.fine_hook(&self.bindings)
    }

    /// Records the level set and the face pass (see [`GhostPass::record`]).
    pub fn record(&self, encoder: &mut impl Encoder) {
        self.pass
            .record(encoder, &self.bindings, self.cells, self.faces);
    }
}
