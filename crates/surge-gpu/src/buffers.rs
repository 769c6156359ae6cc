//! The three buffer sets of DESIGN.md §2, sized for a grid and a particle capacity, each buffer
//! labelled `surge.<name>` for debuggers.
//!
//! Layouts (all little-endian 32-bit words):
//! - particles: `positions` and `velocities` are `array<vec4<f32>>` (xyz world metres / m/s, w = 1 / 0)
//!   so they bind directly as vertex buffers for drawing; `affine` holds the APIC vectors of all
//!   particles for u, then v, then w (`array<vec4<f32>>`, 3·N); `cell_of` and `sorted` are `u32`.
//! - field: face buffers (`velocity`, `velocity_old`, `weight` f32, `valid` u32) hold u, then v, then w,
//!   each x fastest (`GpuParams::face_counts` gives the split); `cell_type` u32, `pressure` f32 (Pa).
//! - scratch: per-cell `u32` bin counters and offsets, scan and reduction partials, solver vectors,
//!   extrapolation ping-pong, and the `status` flags word block.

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

/// Element counts that size every buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sizes {
    /// Cells.
    pub cells: u64,
    /// Faces of u + v + w.
    pub faces: u64,
    /// Particle capacity.
    pub particles: u64,
    /// Whether the APIC affine vectors are stored (3 × 16 bytes a particle, the largest buffer).
    pub affine: bool,
}

impl Sizes {
    /// Sizes of `grid` with room for `particles`.
    pub fn new(grid: &Grid, particles: u64) -> Self {
        let faces = (0..3).map(|a| grid.face_count(a) as u64).sum();
        Self {
            cells: grid.cell_count() as u64,
            faces,
            particles: particles.max(1),
            affine: true,
        }
    }

    /// The same sizes with (`true`, the default) or without the APIC affine buffer: only APIC needs
    /// it, and without it the largest particle buffer is a third as big.
    pub fn with_affine(mut self, affine: bool) -> Self {
        self.affine = affine;
        self
    }

    /// Particles the affine buffer holds room for (0 without it).
    pub fn affine_particles(&self) -> u64 {
        if self.affine { self.particles } else { 0 }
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

    /// The largest single buffer, bytes (what `max_storage_buffer_binding_size` must allow).
    pub fn largest_buffer(&self) -> u64 {
        (3 * self.affine_particles() * VEC4)
            .max(self.particles * VEC4)
            .max(self.faces * WORD)
            .max((self.cells + 1) * WORD)
    }

    /// Device memory of all three sets, bytes.
    pub fn total_bytes(&self) -> u64 {
        let particles = self.particles * (2 * VEC4 + 2 * WORD) + 3 * self.affine_particles() * VEC4;
        let field = self.faces * 4 * WORD + self.cells * 2 * WORD;
        let scratch = self.cells * 8 * WORD
            + 2 * Self::partial_words(self.cells) * WORD
            + self.faces * 2 * WORD
            + (STATUS_WORDS + SCALAR_WORDS) * WORD;
        particles + field + scratch
    }

    /// Refuses, before any allocation, sizes beyond the device's buffer limits, naming the limit
    /// and the need.
    pub fn check(&self, limits: &wgpu::Limits) -> Result<(), GpuError> {
        let largest = self.largest_buffer();
        let binding = limits.max_storage_buffer_binding_size;
        if largest > binding {
            return Err(GpuError::Limit {
                what: "max_storage_buffer_binding_size",
                need: format!("{} MiB in one buffer", largest.div_ceil(1 << 20)),
                limit: format!("{} MiB", binding >> 20),
            });
        }
        if largest > limits.max_buffer_size {
            return Err(GpuError::Limit {
                what: "max_buffer_size",
                need: format!("{} MiB in one buffer", largest.div_ceil(1 << 20)),
                limit: format!("{} MiB", limits.max_buffer_size >> 20),
            });
        }
        Ok(())
    }
}

fn storage(
    device: &wgpu::Device,
    name: &str,
    bytes: u64,
    extra: wgpu::BufferUsages,
) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(&format!("surge.{name}")),
        size: bytes.max(16).next_multiple_of(16),
        usage: wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_SRC
            | wgpu::BufferUsages::COPY_DST
            | extra,
        mapped_at_creation: false,
    })
}

/// Particle variables.
#[derive(Debug)]
pub struct ParticleBuffers {
    /// `array<vec4<f32>>`: xyz world metres, w = 1. Also usable as a vertex buffer.
    pub positions: wgpu::Buffer,
    /// `array<vec4<f32>>`: xyz m/s, w = 0. Also usable as a vertex buffer.
    pub velocities: wgpu::Buffer,
    /// `array<vec4<f32>>`, 3·capacity: APIC vectors c_u of every particle, then c_v, then c_w (1/s).
    pub affine: wgpu::Buffer,
    /// `array<u32>`: the cell holding each particle.
    pub cell_of: wgpu::Buffer,
    /// `array<u32>`: particle indices sorted by cell, ascending within a cell (stable).
    pub sorted: wgpu::Buffer,
    /// Particles the buffers hold room for.
    pub capacity: u64,
}

impl ParticleBuffers {
    /// Allocates room for `capacity` particles, with the APIC affine buffer.
    pub fn new(device: &wgpu::Device, capacity: u64) -> Self {
        Self::with_affine(device, capacity, true)
    }

    /// Allocates room for `capacity` particles; the affine buffer only when `affine` (a 16-byte
    /// stand-in otherwise, never read: only APIC reads or writes it).
    pub fn with_affine(device: &wgpu::Device, capacity: u64, affine: bool) -> Self {
        let affine_particles = if affine { capacity } else { 0 };
        let vertex = wgpu::BufferUsages::VERTEX;
        let none = wgpu::BufferUsages::empty();
        Self {
            positions: storage(device, "particle_positions", capacity * VEC4, vertex),
            velocities: storage(device, "particle_velocities", capacity * VEC4, vertex),
            affine: storage(device, "particle_affine", 3 * affine_particles * VEC4, none),
            cell_of: storage(device, "particle_cell", capacity * WORD, none),
            sorted: storage(device, "particle_sorted", capacity * WORD, none),
            capacity,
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
        }
    }
}

/// The uniform parameter block ([`surge_core::gpu::GpuParams`]).
pub fn params_buffer(device: &wgpu::Device) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("surge.params"),
        size: std::mem::size_of::<surge_core::gpu::GpuParams>() as u64,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}
