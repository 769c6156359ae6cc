//! Surface reconstruction on the GPU: the smoothed particle level set of Zhu & Bridson
//! (2005) sampled on a node grid, meshed by marching tetrahedra, from a particle position buffer
//! already on the device (the simulation's own, see [`GpuSurface::for_simulation`]), so no
//! particle readback is needed. The CPU twin is `surge_io::surface`: the same node grid, bins,
//! kernel, wall cap and triangulation, and the mesh it defines (`surge_io::surface::march`):
//! the same vertices in the same order (edge-slot order) and the same triangles (cube order, then
//! tetrahedron order), positions equal to float rounding. Both produce the types of
//! [`surge_core::surface`] ([`LevelSet`], [`Mesh`], [`SurfaceParams`]).
//!
//! Passes, each its own compute pass in one command buffer:
//! 1. `surface_bin.wgsl`: particles into bins of at least R / 2 (`SurfaceParams::bin_size`;
//!    count with integer atomics → exclusive scan (`bin_scan.wgsl`) → scatter → per-bin insertion
//!    sort by original particle id), the CPU's stable bins whatever the slot order.
//! 2. `surface_phi.wgsl`: φ at every node, a gather over the bins the node's R-ball touches.
//! 3. `surface_mesh.wgsl`: per node its crossed edges (a vertex each) and its cube's triangles,
//!    two exclusive scans, then every vertex and triangle written at its scanned index.
//!
//! Nothing depends on thread scheduling: the only atomics count integers, every float sum runs in
//! the CPU's order, and every output slot comes from a scan. [`GpuSurface::mesh`] waits twice: for
//! the vertex and triangle totals (8 bytes, to size the outputs), then for the mesh itself.

use std::sync::Arc;

use glam::Vec3;
use surge_core::gpu::GpuParams;
use surge_core::gpu_surface::GpuSurfaceParams;
use surge_core::surface::{LevelSet, Mesh, SurfaceParams};

use crate::GpuError;
use crate::buffers::Sizes;
use crate::kernel::{Binding, ComputeKernel};
use crate::passes::bin::{MAX_SCAN_LEVELS, scan_kernels, scan_levels};
use crate::{GpuSimulation, Pipelines, pass_module};

const WORD: u64 = 4;
/// Floats of one output vertex: position x y z (m), then the unit outward normal.
const VERTEX_FLOATS: u64 = 6;

/// The sample grid and bins of `surge_io::surface::particle_level_set` for `domain` (m) and
/// `params`, as the shaders' uniform block (particle count 0).
pub fn surface_uniform(domain: Vec3, params: &SurfaceParams) -> GpuSurfaceParams {
    let (origin, nodes) = LevelSet::grid_for_domain(domain, params.spacing);
    // As the CPU's `Bins::new`: floor(L / b) bins per axis (at least one, b the least bin edge
    // of `SurfaceParams::bin_size`), edge L / n.
    let bins =
        [domain.x, domain.y, domain.z].map(|l| ((l / params.bin_size()).floor().max(1.0)) as usize);
    let size = domain / Vec3::new(bins[0] as f32, bins[1] as f32, bins[2] as f32);
    let count = |d: [usize; 3]| (d[0] * d[1] * d[2]) as u32;
    GpuSurfaceParams {
        nodes: [
            nodes[0] as u32,
            nodes[1] as u32,
            nodes[2] as u32,
            count(nodes),
        ],
        bins: [bins[0] as u32, bins[1] as u32, bins[2] as u32, count(bins)],
        origin_spacing: [origin.x, origin.y, origin.z, params.spacing],
        domain_radius: [domain.x, domain.y, domain.z, params.radius],
        bin_size_kernel: [size.x, size.y, size.z, params.kernel_radius],
        smoothing: params.smoothing,
        keep: params.keep(),
        smoothing_weight: params.smoothing_weight,
        ..Default::default()
    }
}

/// Bind group 0 of `surface_bin.wgsl` (every entry point), in `@binding` order.
pub(crate) const BIN: [Binding; 8] = {
    use Binding::{ReadOnly, ReadWrite, Uniform};
    [
        Uniform, ReadOnly, ReadOnly, ReadWrite, ReadWrite, ReadOnly, ReadWrite, ReadWrite,
    ]
};
/// Bind group 0 of `surface_phi.wgsl`, in `@binding` order.
pub(crate) const PHI: [Binding; 5] = {
    use Binding::{ReadOnly, ReadWrite, Uniform};
    [Uniform, ReadOnly, ReadOnly, ReadOnly, ReadWrite]
};
/// Bind group 0 of `surface_smooth.wgsl` (every entry point), in `@binding` order: the uniform,
/// `src`, `raw`, `dst`.
pub(crate) const SMOOTH: [Binding; 4] = {
    use Binding::{ReadOnly, ReadWrite, Uniform};
    [Uniform, ReadOnly, ReadOnly, ReadWrite]
};
/// Bind group 0 of `surface_mesh.wgsl` (every entry point), in `@binding` order.
pub(crate) const MESH: [Binding; 9] = {
    use Binding::{ReadOnly, ReadWrite, Uniform};
    [
        Uniform, ReadOnly, ReadWrite, ReadWrite, ReadWrite, ReadOnly, ReadOnly, ReadWrite,
        ReadWrite,
    ]
};

/// The pipelines of the reconstruction: binning, φ, marching tetrahedra, and the scan they share.
#[derive(Debug)]
pub struct SurfacePipelines {
    bin_count: ComputeKernel,
    bin_scatter: ComputeKernel,
    bin_sort: ComputeKernel,
    /// `bin_scan.wgsl`'s `scan` at level 0 ..= 3, then `add` at level 1 ..= 3.
    scan: Vec<ComputeKernel>,
    add: Vec<ComputeKernel>,
    phi: ComputeKernel,
    /// `surface_smooth.wgsl`'s `smooth_x`, `smooth_y`, `smooth_z`.
    smooth: [ComputeKernel; 3],
    walls: ComputeKernel,
    mesh_count: ComputeKernel,
    mesh_vertices: ComputeKernel,
    mesh_triangles: ComputeKernel,
}

/// Entry point `entry` of `module` on `base`'s bind group layout (one layout for a module's entries).
fn sibling(
    device: &wgpu::Device,
    module: &wgpu::ShaderModule,
    base: &ComputeKernel,
    pass: &str,
    entry: &str,
) -> ComputeKernel {
    let label = format!("surge.{pass}.{entry}");
    let pipeline = crate::kernel::create_pipeline(device, &label, &base.layout, module, entry, &[]);
    ComputeKernel {
        label,
        pipeline,
        layout: base.layout.clone(),
    }
}

impl SurfacePipelines {
    /// Compiles the three surface shaders and the scan.
    pub fn new(device: &wgpu::Device) -> Self {
        let bin = pass_module!(device, "surface_bin");
        let bin_count = ComputeKernel::new(device, &bin, "surface_bin", "count", &BIN);
        let bin_scatter = sibling(device, &bin, &bin_count, "surface_bin", "scatter");
        let bin_sort = sibling(device, &bin, &bin_count, "surface_bin", "sort");
        let (scan, add) = scan_kernels(device, "surface_scan");
        let phi_module = pass_module!(device, "surface_phi");
        let phi = ComputeKernel::new(device, &phi_module, "surface_phi", "main", &PHI);
        let smooth_module = pass_module!(device, "surface_smooth");
        let walls = ComputeKernel::new(device, &smooth_module, "surface_smooth", "walls", &SMOOTH);
        let smooth = ["smooth_x", "smooth_y", "smooth_z"]
            .map(|entry| sibling(device, &smooth_module, &walls, "surface_smooth", entry));
        let mesh = pass_module!(device, "surface_mesh");
        let mesh_count = ComputeKernel::new(device, &mesh, "surface_mesh", "count", &MESH);
        let mesh_vertices = sibling(device, &mesh, &mesh_count, "surface_mesh", "emit_vertices");
        let mesh_triangles = sibling(device, &mesh, &mesh_count, "surface_mesh", "emit_triangles");
        Self {
            bin_count,
            bin_scatter,
            bin_sort,
            scan,
            add,
            phi,
            smooth,
            walls,
            mesh_count,
            mesh_vertices,
            mesh_triangles,
        }
    }

    /// Records the exclusive scan of `n` counts bound in `group` (see `bin_scan.wgsl`).
    fn record_scan(&self, encoder: &mut wgpu::CommandEncoder, group: &wgpu::BindGroup, n: u32) {
        let levels = scan_levels(n);
        let used = levels.len().min(MAX_SCAN_LEVELS);
        for (l, &len) in levels.iter().enumerate().take(used) {
            self.scan[l].record(encoder, group, len);
        }
        for l in (1..used).rev() {
            self.add[l - 1].record(encoder, group, levels[l - 1]);
        }
    }
}

/// The particles a [`GpuSurface`] reads: slot `s < capacity` of `positions`
/// (`array<vec4<f32>>`, xyz world metres) and, optionally, `ids[s]`, the particle's original
/// index (the order its bins list it in, and so the order of the float sums; without `ids` the
/// slot order).
#[derive(Clone, Copy, Debug)]
pub struct ParticleSource<'a> {
    /// Positions, `array<vec4<f32>>` of at least `capacity` entries (STORAGE usage).
    pub positions: &'a wgpu::Buffer,
    /// Original index of each slot, `array<u32>` (a permutation of the live slots), or `None`.
    pub ids: Option<&'a wgpu::Buffer>,
    /// Slots in `positions`: the most particles a call may name.
    pub capacity: u32,
}

/// The reconstruction's bind groups and buffers for one domain, parameter set and particle source.
#[derive(Debug)]
pub struct GpuSurface {
    pipelines: Arc<SurfacePipelines>,
    uniform: GpuSurfaceParams,
    capacity: u32,
    surface_buffer: wgpu::Buffer,
    bin_count: wgpu::Buffer,
    bin_cursor: wgpu::Buffer,
    phi: wgpu::Buffer,
    /// The filter's output (and, before the walls, its input).
    phi_filtered: wgpu::Buffer,
    /// φ as sampled, before the filter.
    phi_raw: wgpu::Buffer,
    edge_mask: wgpu::Buffer,
    vertex_count: wgpu::Buffer,
    tri_count: wgpu::Buffer,
    vertex_offset: wgpu::Buffer,
    tri_offset: wgpu::Buffer,
    /// Mesh outputs and their capacities (vertices, triangles); grown on demand.
    vertices: wgpu::Buffer,
    triangles: wgpu::Buffer,
    output_capacity: (u64, u64),
    bin_group: wgpu::BindGroup,
    phi_group: wgpu::BindGroup,
    /// `surface_smooth.wgsl`: φ → φ_filtered (the axes); φ_filtered → φ (the walls).
    smooth_group: wgpu::BindGroup,
    walls_group: wgpu::BindGroup,
    scan_bins: wgpu::BindGroup,
    scan_vertices: wgpu::BindGroup,
    scan_triangles: wgpu::BindGroup,
    mesh_group: wgpu::BindGroup,
    limits: wgpu::Limits,
}

/// A storage buffer of `bytes` (at least 16), labelled `surge.<name>`, refused beyond the
/// device's limits.
fn storage(
    device: &wgpu::Device,
    name: &str,
    bytes: u64,
    limits: &wgpu::Limits,
) -> Result<wgpu::Buffer, GpuError> {
    let size = bytes.max(16).next_multiple_of(16);
    let limit = limits
        .max_storage_buffer_binding_size
        .min(limits.max_buffer_size);
    if size > limit {
        return Err(GpuError::Limit {
            what: "max_storage_buffer_binding_size (surface reconstruction)",
            need: format!("{size} bytes for surge.{name}"),
            limit: format!("{limit} bytes"),
        });
    }
    Ok(crate::alloc::buffer(
        device,
        &wgpu::BufferDescriptor {
            label: Some(&format!("surge.{name}")),
            size,
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        },
    ))
}

/// A uniform buffer holding `data`.
fn uniform<T: bytemuck::Pod>(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    name: &str,
    data: &T,
) -> wgpu::Buffer {
    let buffer = crate::alloc::buffer(
        device,
        &wgpu::BufferDescriptor {
            label: Some(&format!("surge.{name}")),
            size: std::mem::size_of::<T>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        },
    );
    queue.write_buffer(&buffer, 0, bytemuck::bytes_of(data));
    buffer
}

/// `bin_scan.wgsl`'s parameter block for a scan of `n` elements (it reads only `dims.w`).
fn scan_params(n: u32) -> GpuParams {
    GpuParams {
        dims: [n, 1, 1, n],
        ..Default::default()
    }
}

impl GpuSurface {
    /// Prepares the reconstruction of particles in the box `[0, domain]` (m) with `params` (the
    /// CPU's `surge_io::surface::particle_level_set` parameters) from `source`, compiling its
    /// pipelines ([`Self::with_pipelines`] shares a device's). Refuses, with [`GpuError::Limit`],
    /// a device short of the limits its pipelines need, and a sample grid or particle count whose
    /// buffers exceed the device's binding limit.
    pub fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        domain: Vec3,
        params: &SurfaceParams,
        source: ParticleSource<'_>,
    ) -> Result<Self, GpuError> {
        crate::limits::check_set(device, crate::limits::PassSet::Surface)?;
        let pipelines = Arc::new(SurfacePipelines::new(device));
        Self::on(pipelines, device, queue, domain, params, source)
    }

    /// [`Self::new`] on the device's shared `pipelines` (compiled there the first time).
    pub fn with_pipelines(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        domain: Vec3,
        params: &SurfaceParams,
        source: ParticleSource<'_>,
        pipelines: &Pipelines,
    ) -> Result<Self, GpuError> {
        pipelines.check_device(device)?;
        Self::on(pipelines.surface()?, device, queue, domain, params, source)
    }

    fn on(
        pipelines: Arc<SurfacePipelines>,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        domain: Vec3,
        params: &SurfaceParams,
        source: ParticleSource<'_>,
    ) -> Result<Self, GpuError> {
        let limits = device.limits();
        let u = surface_uniform(domain, params);
        let nodes = u64::from(u.nodes[0]) * u64::from(u.nodes[1]) * u64::from(u.nodes[2]);
        // Vertex indices (≤ 7 a node) and triangle indices (≤ 12 a node) must fit a u32.
        if nodes > u64::from(u32::MAX / 12) {
            return Err(GpuError::Limit {
                what: "surface sample nodes",
                need: format!("{nodes} nodes"),
                limit: format!("{}", u32::MAX / 12),
            });
        }
        let n = u64::from(u.nodes[3]);
        let bins = u64::from(u.bins[3]);
        let particles = u64::from(source.capacity);
        let partials = Sizes::partial_words(n.max(bins)) * WORD;
        let buf = |name: &str, bytes: u64| storage(device, name, bytes, &limits);
        let bin_of = buf("surface_bin_of", particles * WORD)?;
        let bin_count = buf("surface_bin_count", bins * WORD)?;
        let bin_offset = buf("surface_bin_offset", (bins + 1) * WORD)?;
        let bin_cursor = buf("surface_bin_cursor", bins * WORD)?;
        let sorted = buf("surface_sorted", particles * WORD)?;
        let scan_partials = buf("surface_scan_partials", partials)?;
        let phi = buf("surface_phi", n * WORD)?;
        let phi_filtered = buf("surface_phi_filtered", n * WORD)?;
        let phi_raw = buf("surface_phi_raw", n * WORD)?;
        let edge_mask = buf("surface_edge_mask", n * WORD)?;
        let vertex_count = buf("surface_vertex_count", n * WORD)?;
        let tri_count = buf("surface_tri_count", n * WORD)?;
        let vertex_offset = buf("surface_vertex_offset", (n + 1) * WORD)?;
        let tri_offset = buf("surface_tri_offset", (n + 1) * WORD)?;
        let vertices = buf("surface_vertices", 0)?;
        let triangles = buf("surface_triangles", 0)?;
        let identity;
        let ids = match source.ids {
            Some(ids) => ids,
            None => {
                identity = buf("surface_identity_ids", particles * WORD)?;
                let slots: Vec<u32> = (0..source.capacity).collect();
                queue.write_buffer(&identity, 0, bytemuck::cast_slice(&slots));
                &identity
            }
        };
        let surface_buffer = uniform(device, queue, "surface_params", &u);
        let bin_group = pipelines.bin_count.bind(
            device,
            &[
                &surface_buffer,
                source.positions,
                ids,
                &bin_of,
                &bin_count,
                &bin_offset,
                &bin_cursor,
                &sorted,
            ],
        );
        let phi_group = pipelines.phi.bind(
            device,
            &[
                &surface_buffer,
                source.positions,
                &sorted,
                &bin_offset,
                &phi,
            ],
        );
        // φ → φ_filtered along one axis; φ_filtered → φ, kept from erasing thin features and
        // capped by the walls.
        let smooth_group = pipelines
            .walls
            .bind(device, &[&surface_buffer, &phi, &phi_raw, &phi_filtered]);
        let walls_group = pipelines
            .walls
            .bind(device, &[&surface_buffer, &phi_filtered, &phi_raw, &phi]);
        let scan_group = |name: &str, len: u32, counts: &wgpu::Buffer, offsets: &wgpu::Buffer| {
            let p = uniform(device, queue, name, &scan_params(len));
            pipelines.scan[0].bind(device, &[&p, counts, offsets, &scan_partials])
        };
        let scan_bins = scan_group("surface_scan_bins", u.bins[3], &bin_count, &bin_offset);
        let scan_vertices = scan_group(
            "surface_scan_vertices",
            u.nodes[3],
            &vertex_count,
            &vertex_offset,
        );
        let scan_triangles = scan_group(
            "surface_scan_triangles",
            u.nodes[3],
            &tri_count,
            &tri_offset,
        );
        let mesh_group = Self::bind_mesh(
            &pipelines,
            device,
            &surface_buffer,
            [
                &phi,
                &edge_mask,
                &vertex_count,
                &tri_count,
                &vertex_offset,
                &tri_offset,
                &vertices,
                &triangles,
            ],
        );
        Ok(Self {
            pipelines,
            uniform: u,
            capacity: source.capacity,
            surface_buffer,
            bin_count,
            bin_cursor,
            phi,
            phi_filtered,
            phi_raw,
            edge_mask,
            vertex_count,
            tri_count,
            vertex_offset,
            tri_offset,
            vertices,
            triangles,
            output_capacity: (0, 0),
            bin_group,
            phi_group,
            smooth_group,
            walls_group,
            scan_bins,
            scan_vertices,
            scan_triangles,
            mesh_group,
            limits,
        })
    }

    /// [`Self::new`] on `sim`'s own particle buffers (live slots, in cell order while reordered,
    /// with [`GpuSimulation::ids`] as the bin order) in its scene's domain, and on its device's
    /// shared pipelines ([`GpuSimulation::pipelines`]): meshing a frame then reads nothing back but
    /// the mesh. The simulation must keep its particles in one chunk (a
    /// [`GpuError::Limit`] otherwise; the caller may read the particles back and mesh on the CPU).
    pub fn for_simulation(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        sim: &GpuSimulation,
        params: &SurfaceParams,
    ) -> Result<Self, GpuError> {
        let chunks = sim.particles();
        let [chunk] = chunks else {
            return Err(GpuError::Limit {
                what: "max_storage_buffer_binding_size (the surface reconstruction binds every particle at once)",
                need: format!("{} particle chunks", chunks.len()),
                limit: "1 chunk".into(),
            });
        };
        let [x, y, z] = sim.scene().domain.size.map(|s| s as f32);
        Self::with_pipelines(
            device,
            queue,
            Vec3::new(x, y, z),
            params,
            ParticleSource {
                positions: &chunk.positions,
                ids: Some(sim.ids()),
                capacity: chunk.count,
            },
            sim.pipelines(),
        )
    }

    fn bind_mesh(
        pipelines: &SurfacePipelines,
        device: &wgpu::Device,
        surface: &wgpu::Buffer,
        buffers: [&wgpu::Buffer; 8],
    ) -> wgpu::BindGroup {
        let mut all = vec![surface];
        all.extend(buffers);
        pipelines.mesh_count.bind(device, &all)
    }

    /// The shaders' uniform block (the sample grid and bins).
    pub fn params(&self) -> &GpuSurfaceParams {
        &self.uniform
    }

    /// φ at every node after [`Self::record_level_set`] (`array<f32>`, m, index
    /// `i + nx·(j + ny·k)`).
    pub fn phi_buffer(&self) -> &wgpu::Buffer {
        &self.phi
    }

    /// Writes the live particle count (refusing more than the source's capacity).
    fn set_particles(&mut self, queue: &wgpu::Queue, particles: u32) -> Result<(), GpuError> {
        if particles > self.capacity {
            return Err(GpuError::Limit {
                what: "surface particle source",
                need: format!("{particles} particles"),
                limit: format!("{} slots", self.capacity),
            });
        }
        self.uniform.particle_count = particles;
        queue.write_buffer(&self.surface_buffer, 0, bytemuck::bytes_of(&self.uniform));
        Ok(())
    }

    /// Writes the live particle count (at most the source's capacity, [`GpuError::Limit`]
    /// otherwise) and records the bins and φ for it into `encoder`: the level set of the particles
    /// as the encoder's submission finds them, left on the device in [`Self::phi_buffer`] (the
    /// live renderer's per-frame use, [`crate::live`]).
    pub fn record_level_set_of(
        &mut self,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        particles: u32,
    ) -> Result<(), GpuError> {
        self.set_particles(queue, particles)?;
        self.record_level_set(encoder);
        Ok(())
    }

    /// Records the bins and φ for the particle count last written (see [`Self::level_set`]).
    pub fn record_level_set(&self, encoder: &mut wgpu::CommandEncoder) {
        let p = &self.pipelines;
        let (particles, bins, nodes) = (
            self.uniform.particle_count,
            self.uniform.bins[3],
            self.uniform.nodes[3],
        );
        encoder.clear_buffer(&self.bin_count, 0, None);
        encoder.clear_buffer(&self.bin_cursor, 0, None);
        p.bin_count.record(encoder, &self.bin_group, particles);
        p.record_scan(encoder, &self.scan_bins, bins);
        p.bin_scatter.record(encoder, &self.bin_group, particles);
        p.bin_sort.record(encoder, &self.bin_group, bins);
        p.phi.record(encoder, &self.phi_group, nodes);
        // The filter, one axis at a time (each axis reads the last one's result), then the walls.
        let bytes = u64::from(nodes) * WORD;
        encoder.copy_buffer_to_buffer(&self.phi, 0, &self.phi_raw, 0, bytes);
        for _ in 0..self.uniform.smoothing {
            for axis in &p.smooth {
                axis.record(encoder, &self.smooth_group, nodes);
                encoder.copy_buffer_to_buffer(&self.phi_filtered, 0, &self.phi, 0, bytes);
            }
        }
        encoder.copy_buffer_to_buffer(&self.phi, 0, &self.phi_filtered, 0, bytes);
        p.walls.record(encoder, &self.walls_group, nodes);
    }

    /// The particle level set of the first `particles` slots, read back (blocking): the GPU twin
    /// of `surge_io::surface::particle_level_set`.
    pub fn level_set(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        particles: u32,
    ) -> Result<LevelSet, GpuError> {
        self.set_particles(queue, particles)?;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("surge.surface.level_set"),
        });
        self.record_level_set(&mut encoder);
        queue.submit([encoder.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Validation(e.to_string()));
        }
        let u = &self.uniform;
        let phi = crate::transfer::read_named(
            device,
            queue,
            &self.phi,
            u.nodes[3] as usize,
            "surface level set",
        )?;
        Ok(LevelSet {
            origin: Vec3::new(
                u.origin_spacing[0],
                u.origin_spacing[1],
                u.origin_spacing[2],
            ),
            spacing: u.origin_spacing[3],
            dims: [
                u.nodes[0] as usize,
                u.nodes[1] as usize,
                u.nodes[2] as usize,
            ],
            phi,
        })
    }

    /// Meshes the first `particles` slots (blocking): the GPU twin of
    /// `surge_io::surface::mesh_particles`, the same vertices and triangles in the same order.
    pub fn mesh(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        particles: u32,
    ) -> Result<Mesh, GpuError> {
        self.set_particles(queue, particles)?;
        let nodes = self.uniform.nodes[3];
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("surge.surface.count"),
        });
        self.record_level_set(&mut encoder);
        let p = &self.pipelines;
        p.mesh_count.record(&mut encoder, &self.mesh_group, nodes);
        p.record_scan(&mut encoder, &self.scan_vertices, nodes);
        p.record_scan(&mut encoder, &self.scan_triangles, nodes);
        let totals = crate::alloc::buffer(
            device,
            &wgpu::BufferDescriptor {
                label: Some("surge.surface_totals"),
                size: 2 * WORD,
                usage: wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            },
        );
        let end = u64::from(nodes) * WORD;
        encoder.copy_buffer_to_buffer(&self.vertex_offset, end, &totals, 0, WORD);
        encoder.copy_buffer_to_buffer(&self.tri_offset, end, &totals, WORD, WORD);
        queue.submit([encoder.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Validation(e.to_string()));
        }
        let [v, t]: [u32; 2] =
            crate::transfer::read_named::<u32>(device, queue, &totals, 2, "surface totals")?
                .try_into()
                .map_err(|_| GpuError::Readback {
                    buffer: "surge.surface_totals".into(),
                    reason: "short read".into(),
                })?;
        let (v, t) = (u64::from(v), u64::from(t));
        if v > self.output_capacity.0 || t > self.output_capacity.1 {
            // Room for 25 % more, so a growing surface does not reallocate every frame.
            let (cv, ct) = (v + v / 4, t + t / 4);
            self.vertices = storage(
                device,
                "surface_vertices",
                cv * VERTEX_FLOATS * WORD,
                &self.limits,
            )?;
            self.triangles = storage(device, "surface_triangles", ct * 3 * WORD, &self.limits)?;
            self.output_capacity = (cv, ct);
            self.mesh_group = Self::bind_mesh(
                &self.pipelines,
                device,
                &self.surface_buffer,
                [
                    &self.phi,
                    &self.edge_mask,
                    &self.vertex_count,
                    &self.tri_count,
                    &self.vertex_offset,
                    &self.tri_offset,
                    &self.vertices,
                    &self.triangles,
                ],
            );
        }
        if t == 0 && v == 0 {
            return Ok(Mesh::default());
        }
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("surge.surface.emit"),
        });
        let p = &self.pipelines;
        p.mesh_vertices
            .record(&mut encoder, &self.mesh_group, nodes);
        p.mesh_triangles
            .record(&mut encoder, &self.mesh_group, nodes);
        queue.submit([encoder.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Validation(e.to_string()));
        }
        let floats: Vec<f32> = crate::transfer::read_named(
            device,
            queue,
            &self.vertices,
            (v * VERTEX_FLOATS) as usize,
            "surface vertices",
        )?;
        let indices: Vec<u32> = crate::transfer::read_named(
            device,
            queue,
            &self.triangles,
            (t * 3) as usize,
            "surface triangles",
        )?;
        let (positions, normals) = floats
            .chunks_exact(VERTEX_FLOATS as usize)
            .map(|f| (Vec3::new(f[0], f[1], f[2]), Vec3::new(f[3], f[4], f[5])))
            .unzip();
        Ok(Mesh {
            positions,
            normals,
            triangles: indices
                .chunks_exact(3)
                .map(|t| [t[0], t[1], t[2]])
                .collect(),
        })
    }
}
