//! Obstacles on the GPU: the solid pass of a substep — φ_s at the grid nodes, then each
//! face's open fraction and solid velocity — and the particle constraint after advection
//! (`shaders/solid.wgsl`; CPU twin `surge_cpu::solid::SolidField::update` and
//! `constrain_particles`).
//!
//! The host writes the substep's obstacle records ([`surge_core::gpu_obstacle::gpu_obstacles`])
//! with [`SolidBuffers::write`] before recording the pass. Only analytic shapes (box, sphere,
//! cylinder) have records; a mesh obstacle is refused by the backend.

use surge_core::Grid;
use surge_core::gpu_obstacle::{GpuObstacle, GpuSolidInfo};

use std::ops::DerefMut;

use crate::buffers::{FieldBuffers, ParticleBuffers, ScratchBuffers, plain_storage};
use crate::kernel::{Binding, ChunkBindGroup, ComputeKernel};
use crate::timestamps::Encoder;
use crate::pass_module;

/// Word of `ScratchBuffers::status` that the constraint counts particles left inside a solid or
/// outside the domain in (`STATUS_PARTICLES_IN_SOLID` in `solid.wgsl`).
pub const STATUS_PARTICLES_IN_SOLID: u64 = 4;
/// Word of `ScratchBuffers::status` holding the largest [`STATUS_PARTICLES_IN_SOLID`] count of
/// any substep since it was cleared (`STATUS_MOST_IN_SOLID` in `solid.wgsl`).
pub const STATUS_MOST_IN_SOLID: u64 = 5;

/// The one bind group layout of every entry point of `solid.wgsl`, in `@binding` order: params,
/// solid info, obstacle records, node φ, open fractions, solid velocities, the chunk's positions,
/// its positions before advection, status, the chunk's info, particle ids, mesh φ values.
pub(crate) const BINDINGS: [Binding; 12] = [
    Binding::Uniform,
    Binding::Uniform,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::Uniform,
    Binding::ReadOnly,
    Binding::ReadOnly,
];

/// The obstacles' buffers.
#[derive(Debug)]
pub struct SolidBuffers {
    /// The [`GpuSolidInfo`] uniform.
    pub info: wgpu::Buffer,
    /// `array<Obstacle>`: one [`GpuObstacle`] per obstacle, the current substep's.
    pub obstacles: wgpu::Buffer,
    /// φ_s at the nodes, `(nx+1)(ny+1)(nz+1)` f32, metres.
    pub node_phi: wgpu::Buffer,
    /// Open fraction of every face (u, then v, then w), f32 in {0} ∪ [MIN_OPEN, 1].
    pub open: wgpu::Buffer,
    /// Normal solid velocity of every face not fully open while anything moves, f32 m/s.
    pub solid_velocity: wgpu::Buffer,
    /// Per particle chunk: the positions before advection (`array<vec4<f32>>`, chunk-sized).
    pub previous: Vec<wgpu::Buffer>,
    /// Cell types before a fill pass of the classification (u32, cells).
    pub cell_before: wgpu::Buffer,
    /// Every mesh obstacle's φ lattice ([`surge_core::gpu_obstacle::gpu_mesh_values`]), f32.
    pub mesh_values: wgpu::Buffer,
    /// Obstacles the record buffer holds.
    pub count: u32,
}

impl SolidBuffers {
    /// Room for `count` obstacles on `grid` and the positions of every chunk of `particles`, with
    /// the meshes' φ values `mesh_values` uploaded.
    pub fn new(
        device: &wgpu::Device,
        grid: &Grid,
        count: u32,
        particles: &ParticleBuffers,
        mesh_values: &[f32],
    ) -> Self {
        let [nx, ny, nz] = grid.dims.map(|n| n as u64);
        let faces: u64 = (0..3).map(|a| grid.face_count(a) as u64).sum();
        let record = std::mem::size_of::<GpuObstacle>() as u64;
        Self {
            info: crate::alloc::buffer(
                device,
                &wgpu::BufferDescriptor {
                    label: Some("surge.solid_info"),
                    size: std::mem::size_of::<GpuSolidInfo>() as u64,
                    usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                },
            ),
            obstacles: plain_storage(device, "obstacles", u64::from(count.max(1)) * record),
            node_phi: plain_storage(device, "solid_node_phi", (nx + 1) * (ny + 1) * (nz + 1) * 4),
            open: plain_storage(device, "face_open", faces * 4),
            solid_velocity: plain_storage(device, "face_solid_velocity", faces * 4),
            previous: particles
                .chunks
                .iter()
                .enumerate()
                .map(|(c, chunk)| {
                    plain_storage(
                        device,
                        &format!("particle_previous_{c}"),
                        u64::from(chunk.count) * 16,
                    )
                })
                .collect(),
            cell_before: plain_storage(device, "cell_type_before", nx * ny * nz * 4),
            mesh_values: crate::alloc::buffer_init(
                device,
                &wgpu::util::BufferInitDescriptor {
                    label: Some("surge.obstacle_mesh_values"),
                    contents: bytemuck::cast_slice(mesh_values),
                    usage: wgpu::BufferUsages::STORAGE,
                },
            ),
            count,
        }
    }

    /// Writes the substep's records (at most the count given to [`Self::new`]) and the info block.
    pub fn write(&self, queue: &wgpu::Queue, records: &[GpuObstacle]) {
        let moving = records.iter().any(|r| r.kind[2] != 0);
        let info = GpuSolidInfo {
            count: records.len().min(self.count as usize) as u32,
            moving: u32::from(moving),
            min_open: surge_core::obstacle::MIN_OPEN,
            margin: surge_core::obstacle::PUSH_MARGIN,
        };
        queue.write_buffer(&self.info, 0, bytemuck::bytes_of(&info));
        if !records.is_empty() {
            let n = records.len().min(self.count as usize);
            queue.write_buffer(&self.obstacles, 0, bytemuck::cast_slice(&records[..n]));
        }
    }
}

/// Pipelines of the solid pass and the particle constraint.
#[derive(Debug)]
pub struct SolidPass {
    nodes: ComputeKernel,
    faces: ComputeKernel,
    constrain: ComputeKernel,
    most_in_solid: ComputeKernel,
}

impl SolidPass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device) -> Self {
        let module = pass_module!(device, "solid");
        let kernel = |entry| ComputeKernel::new(device, &module, "solid", entry, &BINDINGS);
        Self {
            nodes: kernel("nodes"),
            faces: kernel("faces"),
            constrain: kernel("constrain"),
            most_in_solid: kernel("most_in_solid"),
        }
    }

    /// One bind group per particle chunk (the three entry points share the layout; the grid
    /// entries use the first chunk's): params, the solid buffers, the chunk's positions and
    /// saved positions, `status` (the in-solid count), the chunk's info and `particles.ids`.
    pub fn bind(
        &self,
        device: &wgpu::Device,
        params: &wgpu::Buffer,
        solid: &SolidBuffers,
        particles: &ParticleBuffers,
        status: &wgpu::Buffer,
    ) -> Vec<ChunkBindGroup> {
        particles
            .chunks
            .iter()
            .zip(&solid.previous)
            .map(|(chunk, previous)| ChunkBindGroup {
                group: self.nodes.bind(
                    device,
                    &[
                        params,
                        &solid.info,
                        &solid.obstacles,
                        &solid.node_phi,
                        &solid.open,
                        &solid.solid_velocity,
                        &chunk.positions,
                        previous,
                        status,
                        &chunk.info,
                        &particles.ids,
                        &solid.mesh_values,
                    ],
                ),
                count: chunk.count,
            })
            .collect()
    }

    /// Records the grid part over `grid`: node φ, then the faces' open fractions and solid
    /// velocities (every face written).
    pub fn record_grid(&self, encoder: &mut impl Encoder, groups: &[ChunkBindGroup], grid: &Grid) {
        let Some(g) = groups.first() else { return };
        let [nx, ny, nz] = grid.dims;
        let nodes = ((nx + 1) * (ny + 1) * (nz + 1)) as u32;
        let faces: usize = (0..3).map(|a| grid.face_count(a)).sum();
        self.nodes.record(encoder, &g.group, nodes);
        self.faces.record(encoder, &g.group, faces as u32);
    }

    /// Records the copy of every chunk's positions into `solid.previous` (before advection).
    pub fn record_save(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        solid: &SolidBuffers,
        particles: &ParticleBuffers,
    ) {
        for (chunk, previous) in particles.chunks.iter().zip(&solid.previous) {
            encoder.copy_buffer_to_buffer(
                &chunk.positions,
                0,
                previous,
                0,
                u64::from(chunk.count) * 16,
            );
        }
    }

    /// Records the particle constraint over every chunk (after advection and [`Self::record_save`]
    /// before it). It adds the particles left in a solid to `status[STATUS_PARTICLES_IN_SOLID]`.
    pub fn record_constrain(&self, encoder: &mut impl Encoder, groups: &[ChunkBindGroup]) {
        self.constrain.record_chunks(encoder, groups);
    }

    /// Records the substep's constraint with its own count: clears
    /// `status[STATUS_PARTICLES_IN_SOLID]`, constrains every chunk, and folds the count into
    /// `status[STATUS_MOST_IN_SOLID]` (the largest substep's, as the CPU reports it).
    pub fn record_constrain_counted<E: Encoder + DerefMut<Target = wgpu::CommandEncoder>>(
        &self,
        encoder: &mut E,
        groups: &[ChunkBindGroup],
        status: &wgpu::Buffer,
    ) {
        let Some(first) = groups.first() else { return };
        encoder.clear_buffer(status, STATUS_PARTICLES_IN_SOLID * 4, Some(4));
        self.constrain.record_chunks(encoder, groups);
        self.most_in_solid.record(encoder, &first.group, 1);
    }
}

/// The one bind group layout of `solid_grid.wgsl`, in `@binding` order: params, open fractions,
/// solid velocities, node φ, bin counts, cell types, cell types before a fill pass, face
/// velocities, rhs, reduction partials, pressure, known-face flags, the projection's face θ and
/// surface tension's face jump.
pub(crate) const GRID_BINDINGS: [Binding; 14] = [
    Binding::Uniform,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::ReadOnly,
    Binding::ReadOnly,
];

/// Pipelines of the grid passes with face weights (`shaders/solid_grid.wgsl`): what a scene with
/// obstacles runs in place of classify, boundary, the divergence's rhs and max, and project.
#[derive(Debug)]
pub struct SolidGridPass {
    classify: ComputeKernel,
    fill: ComputeKernel,
    boundary: ComputeKernel,
    rhs: ComputeKernel,
    max_partial: ComputeKernel,
    project: ComputeKernel,
}

impl SolidGridPass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device) -> Self {
        let module = pass_module!(device, "solid_grid");
        let kernel =
            |entry| ComputeKernel::new(device, &module, "solid_grid", entry, &GRID_BINDINGS);
        Self {
            classify: kernel("classify"),
            fill: kernel("fill"),
            boundary: kernel("boundary"),
            rhs: kernel("rhs_main"),
            max_partial: kernel("max_partial"),
            project: kernel("project"),
        }
    }

    /// The one bind group of every entry point. The projection divides the pressure difference
    /// across an open face between a fluid and an air cell by that face's `theta` (f32 per face, u
    /// then v then w: [`super::ghost::GhostBindings::theta`] with the ghost-fluid surface, else
    /// all 1) and adds `jump` (f32 per face, Pa: surface tension's `face_jump`, else all 0) to
    /// the air side's pressure; with all-one θ and all-zero jumps it is bit for bit the
    /// projection without either, as [`super::project::ProjectPass::bind`]'s.
    #[allow(clippy::too_many_arguments)]
    pub fn bind(
        &self,
        device: &wgpu::Device,
        params: &wgpu::Buffer,
        solid: &SolidBuffers,
        field: &FieldBuffers,
        scratch: &ScratchBuffers,
        theta: &wgpu::Buffer,
        jump: &wgpu::Buffer,
    ) -> wgpu::BindGroup {
        self.classify.bind(
            device,
            &[
                params,
                &solid.open,
                &solid.solid_velocity,
                &solid.node_phi,
                &scratch.cell_count,
                &field.cell_type,
                &solid.cell_before,
                &field.velocity,
                &scratch.rhs,
                &scratch.reduce_partials,
                &field.pressure,
                &field.valid,
                theta,
                jump,
            ],
        )
    }

    /// Records pass 4 over `cells` cells: the classification, then its
    /// [`surge_core::obstacle::LIQUID_FILL_PASSES`] fill passes (each after a copy of the cell types
    /// into `solid.cell_before`).
    pub fn record_classify<E: Encoder + DerefMut<Target = wgpu::CommandEncoder>>(
        &self,
        encoder: &mut E,
        bind_group: &wgpu::BindGroup,
        solid: &SolidBuffers,
        field: &FieldBuffers,
        cells: u32,
    ) {
        self.classify.record(encoder, bind_group, cells);
        for _ in 0..surge_core::obstacle::LIQUID_FILL_PASSES {
            encoder.copy_buffer_to_buffer(
                &field.cell_type,
                0,
                &solid.cell_before,
                0,
                u64::from(cells) * 4,
            );
            self.fill.record(encoder, bind_group, cells);
        }
    }

    /// Records pass 7 over `faces` faces: closed faces take the solid velocity.
    pub fn record_boundary(
        &self,
        encoder: &mut impl Encoder,
        bind_group: &wgpu::BindGroup,
        faces: u32,
    ) {
        self.boundary.record(encoder, bind_group, faces);
    }

    /// Records pass 8 over `cells` cells: the weighted right-hand side.
    pub fn record_rhs(&self, encoder: &mut impl Encoder, bind_group: &wgpu::BindGroup, cells: u32) {
        self.rhs.record(encoder, bind_group, cells);
    }

    /// Records pass 10 over `faces` faces: the weighted projection.
    pub fn record_project(
        &self,
        encoder: &mut impl Encoder,
        bind_group: &wgpu::BindGroup,
        faces: u32,
    ) {
        self.project.record(encoder, bind_group, faces);
    }

    /// Records the per-workgroup max of the weighted |outflow| over `cells` cells into
    /// `scratch.reduce_partials`; fold it with
    /// [`crate::passes::divergence::DivergencePass::record_max_final`].
    pub fn record_max_partial(
        &self,
        encoder: &mut impl Encoder,
        bind_group: &wgpu::BindGroup,
        cells: u32,
    ) {
        self.max_partial.record(encoder, bind_group, cells);
    }
}
