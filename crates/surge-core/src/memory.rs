//! Host memory a run of a scene needs, estimated before anything is allocated, part by part:
//! what the CPU backend holds (the GPU backend holds less on the host: the seeded particles and
//! their upload copies, and the faces' P2G weights and flags when the particles start moving and it
//! primes its grid), sized from the grid and the particle
//! capacity with the element sizes of the CPU backend's arrays. `surge run` adds the surface
//! mesher's buffers with `--mesh` (`src/limits.rs`), and the GPU backend's device memory is
//! `surge_gpu::memory`. `tests/limits_cli.rs` checks the total against the peak RSS of real runs.

use crate::{PressureSolver, Scene, Transfer};

/// An estimate of the memory a run needs: named parts, bytes.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct MemoryEstimate {
    /// What each part holds and its bytes, in allocation order.
    pub parts: Vec<(&'static str, u64)>,
}

impl MemoryEstimate {
    /// Sum of the parts, bytes.
    pub fn total(&self) -> u64 {
        self.parts.iter().map(|p| p.1).fold(0, u64::saturating_add)
    }

    /// Adds a part (saturating: absurd scenes give `u64::MAX`, refused by any budget).
    pub fn push(&mut self, what: &'static str, bytes: f64) {
        self.parts.push((what, bytes.min(u64::MAX as f64) as u64));
    }

    /// The parts as `what bytes, …` in binary units, for messages.
    pub fn describe(&self) -> String {
        self.parts
            .iter()
            .filter(|p| p.1 > 0)
            .map(|(what, bytes)| format!("{what} {}", crate::scene::human_bytes(*bytes)))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// Bytes of a particle on the host: position and velocity (f32 × 3 each), its cell index and bin
/// slot (u32 each), the velocity G2P samples (f32 × 3; the linear kernel without APIC keeps it),
/// the APIC vectors (3 × f32 × 3), the position before advection (obstacles only), and the
/// sort by cell of `surge_cpu::reorder`: each slot's original index and two gather targets (u32,
/// u32, f32 × 3).
fn particle_bytes(scene: &Scene) -> f64 {
    let s = &scene.solver;
    let apic = s.transfer == Transfer::Apic;
    let mut b = 12.0 + 12.0 + 4.0 + 4.0 + (4.0 + 4.0 + 12.0);
    if s.kernel == crate::Kernel::Linear && !apic {
        b += 12.0;
    }
    if apic {
        b += 36.0;
    }
    if !scene.obstacles.is_empty() {
        b += 12.0;
    }
    b
}

/// Coarse levels of the multigrid hierarchy: cell counts of every level below the finest
/// (each halves every axis, rounding up, down to about 4 cells an axis).
fn coarse_level_cells(dims: [usize; 3]) -> f64 {
    let mut d = dims;
    let mut total = 0.0;
    while d.iter().any(|&n| n > 4) {
        d = d.map(|n| n.div_ceil(2));
        total += d.iter().map(|&n| n as f64).product::<f64>();
    }
    total
}

/// The host memory `scene` needs on the CPU backend with `particles` particles alive at most
/// (`Scene::max_particles`, the seeding bound plus what the emitters add), part by part.
pub fn host_estimate(scene: &Scene, particles: u64) -> MemoryEstimate {
    let dims = scene.cells();
    let [nx, ny, nz] = dims.map(|n| n as f64);
    let cells = nx * ny * nz;
    let faces = (nx + 1.0) * ny * nz + nx * (ny + 1.0) * nz + nx * ny * (nz + 1.0);
    let nodes = (nx + 1.0) * (ny + 1.0) * (nz + 1.0);
    let mut e = MemoryEstimate::default();
    e.push("particles", particles as f64 * particle_bytes(scene));
    // Face velocities, their saved copy and P2G weights (f32), validity flags (u8); cell types
    // (u8), pressure (f64), bin offsets (u32); extrapolation's values and two known-masks (f32).
    e.push(
        "grid",
        faces * (4.0 * 3.0 + 1.0 + 4.0 * 3.0) + cells * (1.0 + 8.0 + 4.0),
    );
    // The Poisson system (diagonal and three off-diagonals, f32), the right-hand side and the
    // CG vectors (five, f64), the preconditioner and per-cell index layout (f64, u32) …
    let fine = cells * (4.0 * 4.0 + 8.0 + 5.0 * 8.0 + 8.0 + 4.0);
    // … and for MGPCG (`auto` switches to it on larger grids) the coarse levels: system, class,
    // layout and four vectors each, and the fine level's scratch vector.
    let multigrid = match scene.solver.pressure {
        PressureSolver::Mgpcg | PressureSolver::Auto => {
            coarse_level_cells(dims) * (4.0 * 4.0 + 1.0 + 4.0 + 4.0 * 8.0) + cells * 8.0
        }
        _ => 0.0,
    };
    e.push("pressure solver", fine);
    e.push("multigrid levels", multigrid);
    if scene.physics.viscosity > 0.0 {
        // One unknown per face: kinds (u8), a 7-point system (f32 × 4), rhs and x (f64), the CG
        // vectors (five, f64), the preconditioner and layout.
        e.push(
            "viscosity solver",
            faces * (1.0 + 4.0 * 4.0 + 8.0 + 8.0 + 5.0 * 8.0 + 8.0 + 4.0),
        );
    }
    if !scene.obstacles.is_empty() {
        // Node φ (f32), per-face open fraction and solid velocity (f32), the face-weighted
        // classification; a mesh obstacle also holds its signed distance field at cell resolution.
        let meshes = scene
            .obstacles
            .iter()
            .filter(|o| matches!(o.shape, crate::ObstacleShape::Mesh(_)))
            .count() as f64;
        e.push(
            "obstacle fields",
            nodes * 4.0 + faces * 8.0 + cells * 1.0 + meshes * nodes * 4.0,
        );
    }
    if scene.physics.volume_correction > 0.0 {
        // The correction's right-hand side and solution (f64 a cell), its face displacements
        // (f32 a face), and its own solver work space (it runs beside the pressure solve): the
        // CG vectors, preconditioner and layout, and its own multigrid levels.
        e.push(
            "volume correction",
            cells * 16.0 + faces * 4.0 + cells * (5.0 * 8.0 + 8.0 + 4.0) + multigrid,
        );
    }
    e
}
