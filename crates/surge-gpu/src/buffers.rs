//! The three buffer sets of docs/ARCHITECTURE.md, "Buffer sets", sized for a grid and a particle
//! capacity, each buffer labelled `surge.<name>` for debuggers.
//!
//! Layouts (all little-endian 32-bit words):
//! - particles, split into chunks ([`ParticleChunk`]): each chunk holds particles
//!   `first .. first + count` in buffers of its own, so that no particle buffer outgrows the
//!   device's `max_storage_buffer_binding_size` or `max_buffer_size`. A chunk's `positions` and
//!   `velocities` are `array<vec4<f32>>` (xyz world metres / m/s, w = 1 / 0) so they bind directly
//!   as vertex buffers for drawing (one draw per chunk); its `affine` holds the APIC vectors of its
//!   particles for u, then v, then w (`array<vec4<f32>>`, 3·count, block stride `count`); its `info`
//!   uniform is a [`ChunkUniform`]. Shaders index the chunk's buffers by the local index l and the
//!   global arrays by `first + l`. There is one chunk whenever everything fits, the common case.
//!   `cell_of`, `sorted` and `ids` (`u32`, one per particle, global indices) are not split.
//! - particle order: global index i is a *slot*; `ids[i]` is the original index (the order the
//!   particles were seeded or given in, the user's order) of the particle in slot i. With one chunk
//!   the reorder pass moves the particles into cell order every substep, so slots are in cell
//!   order and `ids` a permutation; with several chunks nothing is reordered and `ids` stays the
//!   identity. The spare set ([`SpareBuffers`], one chunk only) is the reorder's target and the
//!   frame output's (particles scattered back to the original order).
//! - field: face buffers (`velocity`, `velocity_old`, `weight` f32, `valid` u32) hold u, then v, then w,
//!   each x fastest (`GpuParams::face_counts` gives the split); `cell_type` u32, `pressure` f32 (Pa).
//! - scratch: per-cell `u32` bin counters and offsets, scan and reduction partials, solver vectors,
//!   extrapolation ping-pong, and the `status` flags word block.

use std::ops::Range;

use surge_core::Grid;
use surge_core::gpu::WORKGROUP_SIZE;

use crate::GpuError;

/// Bytes of one particle's `vec4<f32>`.
const VEC4: u64 = 16;
/// Bytes of one `u32`/`f32`.
const WORD: u64 = 4;
/// Words of the status block (see `shaders/shared/common.wgsl` for the flag indices).
pub const STATUS_WORDS: u64 = 16;
/// Words of the solver's scalar block (CG α, β, ρ, residual norms …).
pub const SCALAR_WORDS: u64 = 64;

/// One chunk's uniform block (`Chunk` in `shaders/shared/common.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ChunkUniform {
    /// Global index of the chunk's first particle.
    pub first: u32,
    /// Particles in the chunk (also the block stride of its `affine` buffer).
    pub count: u32,
    /// The chunk's number, from 0.
    pub index: u32,
    /// Chunks in all (P2G divides its running sums in the last one).
    pub chunks: u32,
}

/// Element counts that size every buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sizes {
    /// Cells per axis (sizes the multigrid hierarchy of the pressure solve).
    pub dims: [u32; 3],
    /// Cells.
    pub cells: u64,
    /// Faces of u + v + w.
    pub faces: u64,
    /// Particle capacity.
    pub particles: u64,
    /// Whether the APIC affine vectors are stored (3 × 16 bytes a particle, the largest buffer).
    pub affine: bool,
    /// Most bytes one particle-chunk buffer may take (`u64::MAX`, the default from [`Self::new`]:
    /// one chunk; [`Self::with_limits`] sets it from a device).
    pub chunk_bytes: u64,
}

/// Text of a byte count for messages: whole MiB or KiB where exact, else one decimal.
fn bytes_text(bytes: u64) -> String {
    const MIB: u64 = 1 << 20;
    const KIB: u64 = 1 << 10;
    if bytes >= MIB {
        if bytes.is_multiple_of(MIB) {
            format!("{} MiB", bytes / MIB)
        } else {
            format!("{:.1} MiB", bytes as f64 / MIB as f64)
        }
    } else if bytes >= KIB {
        if bytes.is_multiple_of(KIB) {
            format!("{} KiB", bytes / KIB)
        } else {
            format!("{:.1} KiB", bytes as f64 / KIB as f64)
        }
    } else {
        format!("{bytes} B")
    }
}

impl Sizes {
    /// Sizes of `grid` with room for `particles`, in one chunk.
    pub fn new(grid: &Grid, particles: u64) -> Self {
        let faces = (0..3).map(|a| grid.face_count(a) as u64).sum();
        Self {
            dims: grid.dims.map(|n| n as u32),
            cells: grid.cell_count() as u64,
            faces,
            particles: particles.max(1),
            affine: true,
            chunk_bytes: u64::MAX,
        }
    }

    /// The same sizes with (`true`, the default) or without the APIC affine buffer: only APIC needs
    /// it, and without it the largest particle buffer is a third as big.
    pub fn with_affine(mut self, affine: bool) -> Self {
        self.affine = affine;
        self
    }

    /// The same sizes with particle chunks small enough for `limits`: no chunk buffer beyond
    /// `max_storage_buffer_binding_size` or `max_buffer_size` (nor beyond an earlier, smaller
    /// [`Self::chunk_bytes`]).
    pub fn with_limits(mut self, limits: &wgpu::Limits) -> Self {
        self.chunk_bytes = self
            .chunk_bytes
            .min(limits.max_storage_buffer_binding_size)
            .min(limits.max_buffer_size);
        self
    }

    /// Particles the affine buffer holds room for (0 without it).
    pub fn affine_particles(&self) -> u64 {
        if self.affine { self.particles } else { 0 }
    }

    /// Bytes per particle of the largest chunk buffer: the affine vectors (48) with APIC, else a
    /// position or velocity (16).
    pub fn chunk_bytes_per_particle(&self) -> u64 {
        if self.affine { 3 * VEC4 } else { VEC4 }
    }

    /// Particles per chunk: all of them when every chunk buffer fits [`Self::chunk_bytes`], else
    /// the largest multiple of the workgroup size (256) that fits — but never fewer than 256 or
    /// all of them (a limit below that fails [`Self::check`]).
    pub fn chunk_capacity(&self) -> u64 {
        let fit = self.chunk_bytes / self.chunk_bytes_per_particle();
        if fit >= self.particles {
            return self.particles;
        }
        let wg = u64::from(WORKGROUP_SIZE);
        (fit / wg * wg).max(wg).min(self.particles)
    }

    /// Number of particle chunks.
    pub fn chunk_count(&self) -> u64 {
        self.particles.div_ceil(self.chunk_capacity())
    }

    /// Particle ranges of the chunks, in order: every chunk but the last holds
    /// [`Self::chunk_capacity`] particles.
    pub fn chunk_ranges(&self) -> Vec<Range<u64>> {
        let capacity = self.chunk_capacity();
        (0..self.chunk_count())
            .map(|c| c * capacity..((c + 1) * capacity).min(self.particles))
            .collect()
    }

    /// Words needed by a multi-level scan or reduction over `n` elements, 256 per workgroup.
    pub fn partial_words(n: u64) -> u64 {
        let wg = u64::from(WORKGROUP_SIZE);
        let mut total = 0;
        let mut level = n;
        loop {
            level = level.div_ceil(wg);
            total += level;
            if level <= 1 {
                break;
            }
        }
        total + 8
    }

    /// The buffers that are not split, bytes, with what they hold: the largest of them must fit
    /// one binding.
    fn unsplit_buffers(&self) -> [(&'static str, u64); 3] {
        [
            ("the face buffers", self.faces * WORD),
            // Also the size of `sorted` and `ids`.
            ("the per-particle cell indices", self.particles * WORD),
            ("the cell offsets", (self.cells + 1) * WORD),
        ]
    }

    /// The largest single buffer, bytes (what `max_storage_buffer_binding_size` must allow): the
    /// largest particle-chunk buffer, or a buffer that is not split.
    pub fn largest_buffer(&self) -> u64 {
        let chunk = self.chunk_capacity() * self.chunk_bytes_per_particle();
        self.unsplit_buffers()
            .iter()
            .map(|&(_, bytes)| bytes)
            .fold(chunk, u64::max)
    }

    /// Whether the particles get a spare set (`SpareBuffers`) and are reordered: with one chunk.
    pub fn reorders(&self) -> bool {
        self.chunk_count() == 1
    }

    /// Bytes of one copy of the per-particle chunk data: positions, velocities, affine vectors.
    fn particle_data_bytes(&self) -> u64 {
        self.particles * 2 * VEC4 + 3 * self.affine_particles() * VEC4
    }

    /// Device memory of all three sets, bytes (the spare set included, with one chunk).
    pub fn total_bytes(&self) -> u64 {
        let spare = if self.reorders() {
            self.particle_data_bytes() + self.particles * WORD
        } else {
            0
        };
        let particles = self.particle_data_bytes()
            + self.particles * 3 * WORD
            + spare
            + self.chunk_count() * std::mem::size_of::<ChunkUniform>() as u64;
        let field = self.faces * 4 * WORD + self.cells * 2 * WORD;
        let scratch = self.cells * 8 * WORD
            + 2 * Self::partial_words(self.cells) * WORD
            + self.faces * 2 * WORD
            + (STATUS_WORDS + SCALAR_WORDS) * WORD
            + MultigridBuffers::bytes(self.dims);
        particles + field + scratch
    }

    /// Refuses, before any allocation, sizes beyond the device's buffer limits, naming the limit
    /// and the need. The particle buffers are split into chunks that fit `limits` (see
    /// [`Self::with_limits`]); what cannot be split — the face buffers, the per-particle cell
    /// indices, bin order and original ids (4 bytes a particle), the cell offsets — must fit one
    /// buffer each.
    pub fn check(&self, limits: &wgpu::Limits) -> Result<(), GpuError> {
        let sizes = self.with_limits(limits);
        let chunk = sizes.chunk_capacity() * sizes.chunk_bytes_per_particle();
        let mut needs = vec![(
            format!(
                "{} in one buffer (a particle chunk of {} particles)",
                bytes_text(chunk),
                sizes.chunk_capacity()
            ),
            chunk,
        )];
        needs.extend(sizes.unsplit_buffers().iter().map(|&(what, bytes)| {
            (
                format!("{} in one buffer ({what})", bytes_text(bytes)),
                bytes,
            )
        }));
        let bounds = [
            (
                "max_storage_buffer_binding_size",
                limits.max_storage_buffer_binding_size,
            ),
            ("max_buffer_size", limits.max_buffer_size),
        ];
        for (what, limit) in bounds {
            if let Some((need, _)) = needs.iter().find(|(_, bytes)| *bytes > limit) {
                return Err(GpuError::Limit {
                    what,
                    need: need.clone(),
                    limit: bytes_text(limit),
                });
            }
        }
        Ok(())
    }
}

/// A storage buffer of `bytes` (rounded up to a multiple of 16, at least 16) labelled
/// `surge.<name>`, copyable both ways and with the `extra` usages, from the counted allocator.
fn storage(
    device: &wgpu::Device,
    name: &str,
    bytes: u64,
    extra: wgpu::BufferUsages,
) -> wgpu::Buffer {
    crate::alloc::buffer(
        device,
        &wgpu::BufferDescriptor {
            label: Some(&format!("surge.{name}")),
            size: bytes.max(16).next_multiple_of(16),
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST
                | extra,
            mapped_at_creation: false,
        },
    )
}

/// [`storage`] with no extra usages: the buffers the passes keep of their own.
pub(crate) fn plain_storage(device: &wgpu::Device, name: &str, bytes: u64) -> wgpu::Buffer {
    storage(device, name, bytes, wgpu::BufferUsages::empty())
}

/// A storage buffer like [`storage`]'s holding 0, 1, … `n` − 1 (`u32`), padded with zeros.
fn identity(device: &wgpu::Device, name: &str, n: u64) -> wgpu::Buffer {
    let words = (n * WORD).max(16).next_multiple_of(16) / WORD;
    let contents: Vec<u32> = (0..words as u32)
        .map(|i| if u64::from(i) < n { i } else { 0 })
        .collect();
    crate::alloc::buffer_init(
        device,
        &wgpu::util::BufferInitDescriptor {
            label: Some(&format!("surge.{name}")),
            contents: bytemuck::cast_slice(&contents),
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
        },
    )
}

/// One chunk of the particles: `count` particles from global index `first`, in buffers of their own.
#[derive(Debug)]
pub struct ParticleChunk {
    /// `array<vec4<f32>>`, `count` long: xyz world metres, w = 1. Also usable as a vertex buffer.
    pub positions: wgpu::Buffer,
    /// `array<vec4<f32>>`, `count` long: xyz m/s, w = 0. Also usable as a vertex buffer.
    pub velocities: wgpu::Buffer,
    /// `array<vec4<f32>>`, 3·`count`: APIC vectors c_u of the chunk's particles, then c_v, then
    /// c_w (1/s); a 16-byte stand-in, never read, without APIC.
    pub affine: wgpu::Buffer,
    /// The chunk's `ChunkUniform` (`var<uniform> chunk: Chunk` in the particle passes).
    pub info: wgpu::Buffer,
    /// Global index of the chunk's first particle.
    pub first: u32,
    /// Particles in the chunk.
    pub count: u32,
}

impl ParticleChunk {
    /// Global indices of the chunk's particles.
    pub fn range(&self) -> Range<u32> {
        self.first..self.first + self.count
    }
}

/// The second copy of one chunk's particle arrays: where the reorder pass gathers the particles
/// in cell order before they are copied back, and where the frame output scatters them back into
/// their original order for the frame ring (`passes::reorder`). Its contents are scratch between
/// those two uses.
#[derive(Debug)]
pub struct SpareBuffers {
    /// Like [`ParticleChunk::positions`], for every particle.
    pub positions: wgpu::Buffer,
    /// Like [`ParticleChunk::velocities`], for every particle.
    pub velocities: wgpu::Buffer,
    /// Like [`ParticleChunk::affine`] (3 blocks of `count`; a 16-byte stand-in without APIC).
    pub affine: wgpu::Buffer,
    /// Like [`ParticleBuffers::ids`].
    pub ids: wgpu::Buffer,
    /// Particles (the one chunk's count).
    pub count: u32,
}

/// Particle variables: the per-particle data in chunks ([`ParticleChunk`]), the binning arrays
/// and the original ids whole, and the spare set of the reorder (one chunk only).
#[derive(Debug)]
pub struct ParticleBuffers {
    /// The chunks, in slot order (`chunks[c].first` ascending, contiguous from 0).
    pub chunks: Vec<ParticleChunk>,
    /// `array<u32>`: the cell holding each particle (by slot).
    pub cell_of: wgpu::Buffer,
    /// `array<u32>`: slots sorted by cell, within a cell by original id (stable); after the reorder
    /// pass every slot maps to itself (`sorted[i] = i`), the particles being in that order.
    pub sorted: wgpu::Buffer,
    /// `array<u32>`: the original index of the particle in each slot (a permutation of
    /// 0 .. count; the identity at creation).
    pub ids: wgpu::Buffer,
    /// The reorder's second set of particle arrays: `Some` with one chunk, `None` with several
    /// (the gather would cross chunks, so nothing is reordered).
    pub spare: Option<SpareBuffers>,
    /// Particles the buffers hold room for.
    pub capacity: u64,
}

impl ParticleBuffers {
    /// Allocates room for `sizes.particles` particles in the chunks of `sizes`
    /// ([`Sizes::chunk_ranges`]), with the APIC affine buffers when `sizes.affine` (16-byte
    /// stand-ins otherwise, never read: only APIC reads or writes them), `ids` holding the
    /// identity, and the spare set when there is one chunk ([`Sizes::reorders`]).
    pub fn new(device: &wgpu::Device, sizes: &Sizes) -> Self {
        let vertex = wgpu::BufferUsages::VERTEX;
        let none = wgpu::BufferUsages::empty();
        let ranges = sizes.chunk_ranges();
        let chunks = ranges.len();
        let several = chunks > 1;
        let chunks = ranges
            .iter()
            .enumerate()
            .map(|(c, r)| {
                // One chunk keeps the buffers' usual names; several are numbered.
                let name = |what: &str| {
                    if several {
                        format!("particle_{what}_{c}")
                    } else {
                        format!("particle_{what}")
                    }
                };
                let count = r.end - r.start;
                let affine = if sizes.affine { count } else { 0 };
                let uniform = ChunkUniform {
                    first: r.start as u32,
                    count: count as u32,
                    index: c as u32,
                    chunks: chunks as u32,
                };
                ParticleChunk {
                    positions: storage(device, &name("positions"), count * VEC4, vertex),
                    velocities: storage(device, &name("velocities"), count * VEC4, vertex),
                    affine: storage(device, &name("affine"), 3 * affine * VEC4, none),
                    info: crate::alloc::buffer_init(
                        device,
                        &wgpu::util::BufferInitDescriptor {
                            label: Some(&format!("surge.{}", name("chunk"))),
                            contents: bytemuck::bytes_of(&uniform),
                            usage: wgpu::BufferUsages::UNIFORM,
                        },
                    ),
                    first: uniform.first,
                    count: uniform.count,
                }
            })
            .collect();
        let spare = sizes.reorders().then(|| {
            let count = sizes.particles;
            SpareBuffers {
                positions: storage(device, "spare_positions", count * VEC4, none),
                velocities: storage(device, "spare_velocities", count * VEC4, none),
                affine: storage(
                    device,
                    "spare_affine",
                    3 * sizes.affine_particles() * VEC4,
                    none,
                ),
                ids: storage(device, "spare_ids", count * WORD, none),
                count: count as u32,
            }
        });
        Self {
            chunks,
            cell_of: storage(device, "particle_cell", sizes.particles * WORD, none),
            sorted: storage(device, "particle_sorted", sizes.particles * WORD, none),
            ids: identity(device, "particle_ids", sizes.particles),
            spare,
            capacity: sizes.particles,
        }
    }
}

/// Field variables.
#[derive(Debug)]
pub struct FieldBuffers {
    /// Face velocities u, v, w (f32, m/s).
    pub velocity: wgpu::Buffer,
    /// Saved face velocities after P2G (what FLIP subtracts).
    pub velocity_old: wgpu::Buffer,
    /// P2G weight sums per face (f32; > 0 marks faces particles informed).
    pub weight: wgpu::Buffer,
    /// Known-velocity flags per face (u32 0/1), set by projection and extrapolation.
    pub valid: wgpu::Buffer,
    /// Cell types (u32: 0 air, 1 fluid, 2 solid).
    pub cell_type: wgpu::Buffer,
    /// Pressure at cell centres (f32, Pa).
    pub pressure: wgpu::Buffer,
}

impl FieldBuffers {
    /// Allocates the field of `sizes`.
    pub fn new(device: &wgpu::Device, sizes: &Sizes) -> Self {
        let none = wgpu::BufferUsages::empty();
        Self {
            velocity: storage(device, "face_velocity", sizes.faces * WORD, none),
            velocity_old: storage(device, "face_velocity_old", sizes.faces * WORD, none),
            weight: storage(device, "face_weight", sizes.faces * WORD, none),
            valid: storage(device, "face_valid", sizes.faces * WORD, none),
            cell_type: storage(device, "cell_type", sizes.cells * WORD, none),
            pressure: storage(device, "pressure", sizes.cells * WORD, none),
        }
    }
}

/// Scratch variables: work in flight within a substep.
#[derive(Debug)]
pub struct ScratchBuffers {
    /// Particles per cell (`atomic<u32>` while counting), cells.
    pub cell_count: wgpu::Buffer,
    /// Exclusive prefix sum of `cell_count`: bin starts, cells + 1.
    pub cell_offset: wgpu::Buffer,
    /// Per-cell insertion cursors of the bin scatter (`atomic<u32>`), cells.
    pub cell_cursor: wgpu::Buffer,
    /// Workgroup partials of the multi-level scan (u32).
    pub scan_partials: wgpu::Buffer,
    /// Pressure right-hand side per cell (f32).
    pub rhs: wgpu::Buffer,
    /// Solver vector: residual r (f32, cells).
    pub residual: wgpu::Buffer,
    /// Solver vector: preconditioned residual z (f32, cells).
    pub precond: wgpu::Buffer,
    /// Solver vector: search direction s (f32, cells).
    pub search: wgpu::Buffer,
    /// Solver vector: A·s (f32, cells).
    pub product: wgpu::Buffer,
    /// Workgroup partials of reductions (f32).
    pub reduce_partials: wgpu::Buffer,
    /// Solver scalars (f32/u32 words, see the pressure shaders).
    pub scalars: wgpu::Buffer,
    /// Extrapolation ping-pong values (f32, faces).
    pub extrapolate_values: wgpu::Buffer,
    /// Extrapolation ping-pong flags (u32, faces).
    pub extrapolate_valid: wgpu::Buffer,
    /// Status flags (`atomic<u32>` words): NaN, overflow … read back once per frame.
    pub status: wgpu::Buffer,
    /// The multigrid hierarchy of the `mgpcg` pressure solve.
    pub multigrid: MultigridBuffers,
}

/// Most cells of the coarsest multigrid level: one workgroup solves it in workgroup memory
/// (`coarsest` in `shaders/pressure_mg.wgsl`).
pub const MULTIGRID_COARSEST_CELLS: u64 = WORKGROUP_SIZE as u64;

/// Dims of every level of the `mgpcg` hierarchy on a grid of `dims`, fine first: each level halves
/// every axis rounding up (an axis of 1 stays 1) until a level has at most
/// [`MULTIGRID_COARSEST_CELLS`] cells (or cannot shrink), which is the coarsest.
pub fn multigrid_levels(dims: [u32; 3]) -> Vec<[u32; 3]> {
    let mut out = vec![dims];
    let mut d = dims;
    let cells = |d: [u32; 3]| d.iter().map(|&n| u64::from(n)).product::<u64>();
    while cells(d) > MULTIGRID_COARSEST_CELLS && d.iter().any(|&n| n > 1) {
        d = d.map(|n| n.div_ceil(2));
        out.push(d);
    }
    out
}

/// One coarse level of the multigrid hierarchy.
#[derive(Debug)]
pub struct MultigridLevel {
    /// Cells per axis.
    pub dims: [u32; 3],
    /// Galerkin matrix, four f32 a cell: (diag, +x, +y, +z couplings), the class coded in diag
    /// (> 0 unknown, < 0 Dirichlet, 0 Neumann; see `pressure_mg.wgsl`).
    pub matrix: wgpu::Buffer,
    /// Correction (f32 a cell).
    pub x: wgpu::Buffer,
    /// Right-hand side: the restricted residual (f32 a cell).
    pub b: wgpu::Buffer,
}

/// The `mgpcg` hierarchy: the fine matrix (level 0, whose x and b are the solver's `product` and
/// `residual`) and the coarse levels, rebuilt on the GPU at every solve.
#[derive(Debug)]
pub struct MultigridBuffers {
    /// Cells per axis of level 0 (the grid).
    pub fine_dims: [u32; 3],
    /// Level 0's matrix, one packed u32 a cell (its entries are small integers; layout in
    /// `pressure_mg.wgsl`).
    pub fine_matrix: wgpu::Buffer,
    /// Coarse levels, finest first (empty when the grid is its own coarsest level).
    pub coarse: Vec<MultigridLevel>,
    /// Stand-ins (matrix, x, b) for the coarse slots of the coarsest level's bind group, which
    /// its kernel never touches.
    pub spare: [wgpu::Buffer; 3],
}

impl MultigridBuffers {
    /// Allocates the hierarchy of a grid of `dims`.
    pub fn new(device: &wgpu::Device, dims: [u32; 3]) -> Self {
        let none = wgpu::BufferUsages::empty();
        let cells = |d: [u32; 3]| d.iter().map(|&n| u64::from(n)).product::<u64>();
        let coarse = multigrid_levels(dims)
            .into_iter()
            .skip(1)
            .map(|d| MultigridLevel {
                dims: d,
                matrix: storage(device, "mg_matrix", cells(d) * VEC4, none),
                x: storage(device, "mg_x", cells(d) * WORD, none),
                b: storage(device, "mg_b", cells(d) * WORD, none),
            })
            .collect();
        Self {
            fine_dims: dims,
            fine_matrix: storage(device, "mg_fine_matrix", cells(dims) * WORD, none),
            coarse,
            spare: [
                storage(device, "mg_spare_matrix", VEC4, none),
                storage(device, "mg_spare_x", VEC4, none),
                storage(device, "mg_spare_b", VEC4, none),
            ],
        }
    }

    /// Device memory of the hierarchy of `dims`, bytes.
    pub fn bytes(dims: [u32; 3]) -> u64 {
        let cells = |d: &[u32; 3]| d.iter().map(|&n| u64::from(n)).product::<u64>();
        let levels = multigrid_levels(dims);
        cells(&dims) * WORD
            + levels[1..]
                .iter()
                .map(|d| cells(d) * (VEC4 + 2 * WORD))
                .sum::<u64>()
            + 3 * VEC4
    }
}

impl ScratchBuffers {
    /// Allocates the scratch set of `sizes`.
    pub fn new(device: &wgpu::Device, sizes: &Sizes) -> Self {
        let none = wgpu::BufferUsages::empty();
        let cells = sizes.cells * WORD;
        let partials = Sizes::partial_words(sizes.cells) * WORD;
        Self {
            cell_count: storage(device, "cell_count", cells, none),
            cell_offset: storage(device, "cell_offset", cells + WORD, none),
            cell_cursor: storage(device, "cell_cursor", cells, none),
            scan_partials: storage(device, "scan_partials", partials, none),
            rhs: storage(device, "divergence_rhs", cells, none),
            residual: storage(device, "solver_residual", cells, none),
            precond: storage(device, "solver_precond", cells, none),
            search: storage(device, "solver_search", cells, none),
            product: storage(device, "solver_product", cells, none),
            reduce_partials: storage(device, "reduce_partials", partials, none),
            scalars: storage(device, "solver_scalars", SCALAR_WORDS * WORD, none),
            extrapolate_values: storage(device, "extrapolate_values", sizes.faces * WORD, none),
            extrapolate_valid: storage(device, "extrapolate_valid", sizes.faces * WORD, none),
            status: storage(device, "status", STATUS_WORDS * WORD, none),
            multigrid: MultigridBuffers::new(device, sizes.dims),
        }
    }
}

/// The uniform parameter block ([`surge_core::gpu::GpuParams`]).
pub fn params_buffer(device: &wgpu::Device) -> wgpu::Buffer {
    crate::alloc::buffer(
        device,
        &wgpu::BufferDescriptor {
            label: Some("surge.params"),
            size: std::mem::size_of::<surge_core::gpu::GpuParams>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    const MIB: u64 = 1 << 20;

    /// Lavapipe's limits: 128 MiB per storage binding, 2 GiB per buffer.
    fn lavapipe() -> wgpu::Limits {
        wgpu::Limits {
            max_storage_buffer_binding_size: 128 * MIB,
            max_buffer_size: 2048 * MIB,
            ..wgpu::Limits::default()
        }
    }

    fn limits(binding: u64, buffer: u64) -> wgpu::Limits {
        wgpu::Limits {
            max_storage_buffer_binding_size: binding,
            max_buffer_size: buffer,
            ..wgpu::Limits::default()
        }
    }

    /// Chunk ranges are contiguous from 0, cover every particle, all but the last hold the chunk
    /// capacity (a multiple of 256 when split) and every chunk buffer fits `limits`.
    fn assert_chunks_fit(sizes: &Sizes, limits: &wgpu::Limits) {
        let ranges = sizes.chunk_ranges();
        let capacity = sizes.chunk_capacity();
        assert_eq!(ranges.len() as u64, sizes.chunk_count());
        assert_eq!(ranges[0].start, 0);
        assert_eq!(ranges.last().map(|r| r.end), Some(sizes.particles));
        for pair in ranges.windows(2) {
            assert_eq!(pair[0].end, pair[1].start, "contiguous");
            assert_eq!(pair[0].end - pair[0].start, capacity, "full chunk");
        }
        if ranges.len() > 1 {
            assert_eq!(
                capacity % u64::from(WORKGROUP_SIZE),
                0,
                "capacity {capacity}"
            );
        }
        let bytes = capacity * sizes.chunk_bytes_per_particle();
        assert!(bytes <= limits.max_storage_buffer_binding_size, "{bytes} B");
        assert!(bytes <= limits.max_buffer_size, "{bytes} B");
        // And no larger capacity in steps of 256 would fit.
        if ranges.len() > 1 {
            let next = (capacity + u64::from(WORKGROUP_SIZE)) * sizes.chunk_bytes_per_particle();
            assert!(
                next > limits
                    .max_storage_buffer_binding_size
                    .min(limits.max_buffer_size),
                "capacity {capacity} is not the largest that fits"
            );
        }
    }

    #[test]
    fn everything_that_fits_is_one_chunk() {
        let grid = Grid::new([100, 50, 10], 0.01);
        for affine in [false, true] {
            let n = 400_000;
            let sizes = Sizes::new(&grid, n)
                .with_affine(affine)
                .with_limits(&lavapipe());
            sizes.check(&lavapipe()).expect("fits");
            assert_eq!(sizes.chunk_count(), 1);
            assert_eq!(sizes.chunk_capacity(), n);
            assert_eq!(sizes.chunk_ranges(), vec![0..n]);
            // The largest buffer is what it was before chunks: the whole particle buffer.
            let per = if affine { 48 } else { 16 };
            assert_eq!(sizes.largest_buffer(), per * n);
        }
        // Without limits (Sizes::new alone) there is one chunk whatever the count.
        let big = Sizes::new(&grid, 100_000_000);
        assert_eq!(big.chunk_count(), 1);
    }

    /// 16M particles (2²⁴) on lavapipe's real limits: beyond one 128 MiB binding both with APIC
    /// (48 B a particle: 768 MiB) and without (16 B: 256 MiB), accepted in chunks.
    #[test]
    fn particles_beyond_the_binding_limit_are_split_into_chunks() {
        let grid = Grid::new([256, 128, 128], 0.01);
        let n = 1 << 24;
        let l = lavapipe();
        let apic = Sizes::new(&grid, n).with_limits(&l);
        apic.check(&l)
            .expect("16M particles with APIC are accepted");
        assert_chunks_fit(&apic, &l);
        // ⌊128 MiB / 48 B⌋ = 2 796 202, rounded down to a multiple of 256.
        assert_eq!(apic.chunk_capacity(), 2_796_032);
        assert_eq!(apic.chunk_count(), 7);
        assert_eq!(apic.chunk_ranges()[6], 6 * 2_796_032..n);
        let flip = Sizes::new(&grid, n).with_affine(false).with_limits(&l);
        flip.check(&l)
            .expect("16M particles without APIC are accepted");
        assert_chunks_fit(&flip, &l);
        assert_eq!(flip.chunk_capacity(), 8 * MIB);
        assert_eq!(flip.chunk_count(), 2);
        // The largest buffer is now an unsplit one or a chunk, within the binding.
        assert!(apic.largest_buffer() <= l.max_storage_buffer_binding_size);
        // Total memory does not change with the split but for the chunk uniforms, and the spare
        // set of the reorder that only one chunk has (80 B a particle's data and 4 B its id).
        let one = Sizes::new(&grid, n);
        assert!(one.reorders() && !apic.reorders());
        assert_eq!(
            one.total_bytes() + 6 * std::mem::size_of::<ChunkUniform>() as u64,
            apic.total_bytes() + n * (80 + 4)
        );
    }

    /// A `max_buffer_size` below the binding limit bounds the chunks too; an awkward count leaves a
    /// last chunk that is not a multiple of 256.
    #[test]
    fn chunks_fit_max_buffer_size_too() {
        let grid = Grid::new([10, 10, 10], 0.01);
        let l = limits(64 << 10, 40 << 10);
        for (affine, capacity) in [(true, 768), (false, 2560)] {
            let sizes = Sizes::new(&grid, 9001).with_affine(affine).with_limits(&l);
            sizes.check(&l).expect("fits in chunks");
            assert_chunks_fit(&sizes, &l);
            assert_eq!(sizes.chunk_capacity(), capacity);
            let last = sizes.chunk_ranges().pop().expect("a chunk");
            assert_ne!((last.end - last.start) % 256, 0, "{last:?}");
        }
    }

    #[test]
    fn cell_indices_beyond_the_binding_limit_are_refused() {
        let grid = Grid::new([10, 10, 10], 0.01);
        let l = limits(64 << 10, 1 << 30);
        // cell_of and sorted hold 4 bytes a particle and are not split.
        Sizes::new(&grid, 16 << 10)
            .check(&l)
            .expect("16Ki particles fit");
        let err = Sizes::new(&grid, (16 << 10) + 1)
            .check(&l)
            .expect_err("beyond 64 KiB of cell indices");
        let msg = err.to_string();
        assert!(
            matches!(
                err,
                GpuError::Limit {
                    what: "max_storage_buffer_binding_size",
                    ..
                }
            ),
            "{err:?}"
        );
        assert!(
            msg.contains("cell indices") && msg.contains("64 KiB"),
            "{msg}"
        );
    }

    #[test]
    fn face_buffers_beyond_the_binding_limit_are_refused() {
        // 64³ cells: 3·65·64² faces, 3.05 MiB of f32 in one face buffer.
        let grid = Grid::new([64, 64, 64], 0.01);
        let err = Sizes::new(&grid, 1000)
            .check(&limits(2 * MIB, 1 << 30))
            .expect_err("face buffers cannot be split");
        let msg = err.to_string();
        assert!(
            matches!(
                err,
                GpuError::Limit {
                    what: "max_storage_buffer_binding_size",
                    ..
                }
            ),
            "{err:?}"
        );
        assert!(
            msg.contains("max_storage_buffer_binding_size")
                && msg.contains("face buffers")
                && msg.contains("3.0 MiB")
                && msg.contains("2 MiB"),
            "{msg}"
        );
        // The same need against max_buffer_size names that limit.
        let err = Sizes::new(&grid, 1000)
            .check(&limits(1 << 30, 2 * MIB))
            .expect_err("face buffers cannot be split");
        assert!(
            matches!(
                err,
                GpuError::Limit {
                    what: "max_buffer_size",
                    ..
                }
            ),
            "{err:?}"
        );
    }

    /// A binding too small for 256 particles' affine vectors (12 KiB) cannot be chunked.
    #[test]
    fn a_binding_below_one_workgroup_of_particles_is_refused() {
        let grid = Grid::new([4, 4, 4], 0.01);
        let err = Sizes::new(&grid, 1000)
            .check(&limits(8 << 10, 1 << 30))
            .expect_err("256 · 48 B > 8 KiB");
        let msg = err.to_string();
        assert!(msg.contains("particle chunk of 256 particles"), "{msg}");
        Sizes::new(&grid, 1000)
            .with_affine(false)
            .check(&limits(8 << 10, 1 << 30))
            .expect("256 · 16 B fit 8 KiB");
    }
}
