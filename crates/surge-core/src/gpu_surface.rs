//! The uniform block of the GPU surface reconstruction (`Surface` in `shaders/surface_*.wgsl`),
//! plain data like [`crate::gpu`]. Its layout is checked against naga's reflection in
//! `crates/surge-gpu/tests/shaders.rs`.

use bytemuck::{Pod, Zeroable};

/// The sample grid, the particle bins and the level-set parameters of one reconstruction
/// (`surge_io::surface::particle_level_set`'s, on the GPU). Lengths in metres.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuSurfaceParams {
    /// Nodes of the sample grid along x, y, z, and the node count.
    pub nodes: [u32; 4],
    /// Particle bins along x, y, z, and the bin count.
    pub bins: [u32; 4],
    /// Position of node (0, 0, 0) (xyz, m) and the node spacing h (w, m).
    pub origin_spacing: [f32; 4],
    /// Extent of the domain box `[0, domain]` (xyz, m) and the particle radius r (w, m).
    pub domain_radius: [f32; 4],
    /// Edge of a bin along x, y, z (m) and the kernel radius R (w, m).
    pub bin_size_kernel: [f32; 4],
    /// Live particles (the first `particle_count` slots of the position buffer).
    pub particle_count: u32,
    /// Passes of the level-set filter ([`crate::surface::SurfaceParams::smoothing`]); read by the
    /// host, which records them, not by the shaders.
    pub smoothing: u32,
    /// [`crate::surface::SurfaceParams::keep`], m: the filtered φ is capped at the raw φ + this.
    pub keep: f32,
    /// [`crate::surface::SurfaceParams::smoothing_weight`]: the filter's neighbour weight.
    pub smoothing_weight: f32,
}
