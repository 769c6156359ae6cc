//! The field and scratch variable sets of the CPU backend (docs/ARCHITECTURE.md, "Buffer sets").

use surge_core::{CellType, Grid};

use crate::bin::CellBins;
use crate::extrapolate::ExtrapolateScratch;
use crate::pressure::{PoissonSystem, SolverWorkspace};
use crate::viscosity::ViscosityScratch;

/// Face velocities of a MAC grid, one array per component (`[0]` = u, `[1]` = v, `[2]` = w), m/s.
pub type FaceArrays = [Vec<f32>; 3];

/// Allocates zeroed face arrays for `grid`.
pub fn face_arrays(grid: &Grid) -> FaceArrays {
    [0, 1, 2].map(|a| vec![0.0; grid.face_count(a)])
}

/// Field variables: what the grid knows about the liquid.
#[derive(Clone, Debug)]
pub struct FieldBuffers {
    /// Face velocities, m/s.
    pub velocity: FaceArrays,
    /// Face velocities saved after P2G, before forces (what FLIP subtracts), m/s.
    pub velocity_old: FaceArrays,
    /// P2G kernel weight sums per face; > 0 marks a face that particles informed.
    pub weight: FaceArrays,
    /// Per face: 1 where the velocity is known (set by projection or a wall), else 0.
    pub valid: [Vec<u8>; 3],
    /// Cell types.
    pub cell_type: Vec<CellType>,
    /// Pressure at cell centres, Pa (0 outside the liquid).
    pub pressure: Vec<f64>,
}

impl FieldBuffers {
    /// Zeroed field of `grid`.
    pub fn new(grid: &Grid) -> Self {
        Self {
            velocity: face_arrays(grid),
            velocity_old: face_arrays(grid),
            weight: face_arrays(grid),
            valid: [0, 1, 2].map(|a| vec![0; grid.face_count(a)]),
            cell_type: vec![CellType::Air; grid.cell_count()],
            pressure: vec![0.0; grid.cell_count()],
        }
    }
}

/// Scratch variables: work in flight within one substep.
#[derive(Clone, Debug, Default)]
pub struct ScratchBuffers {
    /// Particles binned by cell.
    pub bins: CellBins,
    /// Right-hand side of the pressure system, scaled so the solution is in Pa.
    pub rhs: Vec<f64>,
    /// The pressure system.
    pub system: PoissonSystem,
    /// Pressure solver work vectors.
    pub solver: SolverWorkspace,
    /// Work arrays of the layer-by-layer extrapolation.
    pub extrapolate: ExtrapolateScratch,
    /// Trilinear grid velocity at each particle, left by G2P for the next advection's first stage.
    pub sampled: Vec<glam::Vec3>,
    /// Whether `sampled` matches the current field and positions (set by G2P, cleared by advection).
    pub sampled_valid: bool,
    /// The viscosity solve's system and vectors (empty while the liquid is inviscid).
    pub viscosity: ViscosityScratch,
    /// The volume correction's vectors (empty while it is off).
    pub volume: crate::volume::VolumeScratch,
    /// The volume correction's solver work vectors (its solve runs beside the pressure solve).
    pub volume_solver: SolverWorkspace,
    /// The ghost-fluid surface's level set at the cell centres, m (`crate::ghost`; empty with
    /// the cell-centre condition).
    pub ghost_phi: Vec<f32>,
    /// The pressure system with the ghost-fluid diagonal, a copy of `system` (which stays first
    /// order) with `crate::ghost::add_ghost_diagonal` applied; the pressure solve and the volume
    /// correction's solve both use it (on the GPU they share the face weights that carry it).
    pub ghost_system: PoissonSystem,
    /// The surface tension's band, indicator and jump (`crate::tension`; empty while σ = 0).
    pub tension: crate::tension::TensionScratch,
}
