//! Plain-data types shared with the WGSL shaders (`shaders/shared/common.wgsl`). Their layout is
//! checked against naga's reflection in `crates/surge-gpu/tests/shaders.rs`, not trusted.

use bytemuck::{Pod, Zeroable};

/// Threads per workgroup of every 1D compute pass; the shaders' `WG` constant matches it.
pub const WORKGROUP_SIZE: u32 = 256;

/// Workgroups per row of a 2D dispatch: a pass over more than `65535 × WORKGROUP_SIZE` elements is
/// dispatched as rows of this many workgroups, and shaders flatten `gid.x + gid.y · ROW_GROUPS · WG`.
pub const ROW_GROUPS: u32 = 32768;

/// Kernel ids of [`GpuParams::kernel`].
pub const KERNEL_LINEAR: u32 = 0;
/// Quadratic B-spline.
pub const KERNEL_QUADRATIC: u32 = 1;
/// Transfer ids of [`GpuParams::transfer`].
pub const TRANSFER_PIC: u32 = 0;
/// FLIP blended with PIC.
pub const TRANSFER_FLIP: u32 = 1;
/// APIC.
pub const TRANSFER_APIC: u32 = 2;

/// The volume correction's uniform block (`Volume` in `shaders/volume.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct VolumeParams {
    /// κ, the scene's `physics.volume_correction`.
    pub kappa: f32,
    /// The rest count, `solver.particles_per_cell`.
    pub particles_per_cell: u32,
    /// 1 when the scene has obstacles (the pass reads their node distances), else 0.
    pub has_solids: u32,
    /// Unused; keeps the block 16 bytes.
    pub reserved: u32,
}

/// The uniform block every pass reads (`Params` in WGSL). Positions are world metres in buffers;
/// shaders convert to grid space (cells) with `inv_dx`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuParams {
    /// Cells along x, y, z, and the cell count.
    pub dims: [u32; 4],
    /// Faces of u, v, w, and their total. The face buffers hold u, then v, then w.
    pub face_counts: [u32; 4],
    /// Gravity, m/s², and the substep's Δt, s, in `w`.
    pub gravity_dt: [f32; 4],
    /// Cell edge, m.
    pub dx: f32,
    /// 1 / dx, 1/m.
    pub inv_dx: f32,
    /// FLIP share of the blend (0 unless the transfer is FLIP).
    pub flip_ratio: f32,
    /// Density, kg/m³.
    pub density: f32,
    /// Live particles.
    pub particle_count: u32,
    /// `KERNEL_LINEAR` or `KERNEL_QUADRATIC`.
    pub kernel: u32,
    /// `TRANSFER_PIC`, `TRANSFER_FLIP` or `TRANSFER_APIC`.
    pub transfer: u32,
    /// The runaway speed bound of the substep, m/s ([`crate::timestep::runaway_speed`]): G2P flags a
    /// particle faster than this as unstable; 0 disables the check.
    pub runaway_speed: f32,
}
