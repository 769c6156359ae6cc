//! The memory-traffic model of `surge bench`: estimated bytes one substep moves, pass by pass.
//!
//! Counting rule: every array a pass reads moves once, every array it writes moves once (a
//! read-modify-write twice), at the element size of the backend's layout ([`Layout`]). Re-reads of
//! neighbours (stencils, interpolation weights, the gather of P2G, MIC(0)'s sweeps) are taken to
//! hit in cache, so the model is a lower bound of the DRAM traffic, the figure a step cannot beat
//! at the device's bandwidth. Scalars, workgroup partials and the GPU's per-substep report row
//! (32 bytes) are negligible and left out, except that the `report` pass counts its 32 bytes.
//!
//! Symbols: P particles, C cells, F faces (u + v + w), U fluid cells (the pressure unknowns), W faces
//! on the domain walls, L extrapolation layers (`ceil(cfl) + 2`), k pressure iterations of the
//! substep, k_ν viscosity iterations of the substep. Element sizes: `v` a particle position or velocity, `t` a cell type, `b` a face's
//! validity flag, `s` a pressure-side scalar (pressure, right-hand side); face velocities, weights,
//! bin counts and indices are 4 bytes.
//!
//! | pass | bytes per substep | what moves |
//! |---|---|---|
//! | advect | `P·2v + F·4` | positions read and written; face velocities read |
//! | bin | `P·(v + 12) + C·12` (GPU `+ P·4`) | positions read; cell of each particle written and read; sorted index written; counts written and read; offsets written; on the GPU the sort reads each particle's original id |
//! | reorder (GPU) | `P·(8v + 28)` (APIC `+ P·12v`) | sorted index read, positions, velocities and ids gathered into the spare set (read and written), sorted index rewritten (read and written), the spare set copied back (read and written); APIC moves the affine vectors the same way. The pass records nothing with reordering off or several particle chunks; `surge bench` then counts 0 |
//! | p2g | `P·(2v + 4) + C·4 + F·8` (APIC `+ P·3v`) | positions, velocities, sorted index; bin offsets; face velocities and weights written |
//! | classify | `C·(4 + t)` | counts read, cell types written |
//! | save | `F·8` | face velocities copied |
//! | gravity | `F·12` | weights read, face velocities read and written |
//! | viscosity | 0 when inviscid; else CPU `F·65 + k_ν·U·216`, GPU `F·(12 + t) + k_ν·3U·52` | CPU, per component: face kinds (1), the system (16), right-hand side and warm start (16), velocities read and written (8), the MIC(0) factor (24), then MIC(0)-PCG iterations over the ≈ U faces of that component at the pressure PCG's 216 bytes per unknown; `k_ν` the iterations summed over the three components. GPU: one Jacobi-CG over all ≈ 3U faces, the pressure PCG's 52 bytes per unknown; setup reads velocities and cell types and writes the right-hand side |
//! | boundary | `C·t + W·4` | cell types read; wall faces written |
//! | divergence | `F·4 + C·(t + s)` | face velocities, cell types read; right-hand side written |
//! | pressure | setup `+ k·(U·u + C·c)` | see [`Layout::pressure`]: bytes per unknown `u` and per cell `c` of one iteration |
//! | project | `F·(12 + b) + C·(2t + s)` | cell types, pressure read; face velocities read and written, flags written; the max-divergence check reads velocities and types again |
//! | extrapolate | `L·F·(8 + 2b)` | each layer reads velocities and flags and writes both |
//! | g2p | `P·3v + F·8` (APIC `+ P·3v`) | positions read, velocities read and written; new and saved face velocities read |
//! | report (GPU) | 32 (viscous: 48) | the solver's report row (and the viscosity solve's) |

use surge_core::{Grid, PressureSolver};

/// Element sizes of one backend, bytes, and its pressure solver's traffic.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Layout {
    /// A particle position or velocity: CPU `Vec3` 12, GPU `vec4<f32>` 16.
    pub vector: f64,
    /// A cell type: CPU `u8` 1, GPU `u32` 4.
    pub cell_type: f64,
    /// A face's validity flag: CPU `u8` 1, GPU `u32` 4.
    pub flag: f64,
    /// Pressure, right-hand side and solver vectors: CPU `f64` 8, GPU `f32` 4.
    pub scalar: f64,
    /// Whether this is the GPU layout (whose solvers differ, see [`Layout::pressure`]).
    pub gpu: bool,
}

/// The CPU backend's layout.
pub const CPU: Layout = Layout {
    vector: 12.0,
    cell_type: 1.0,
    flag: 1.0,
    scalar: 8.0,
    gpu: false,
};

/// The GPU backend's layout.
pub const GPU: Layout = Layout {
    vector: 16.0,
    cell_type: 4.0,
    flag: 4.0,
    scalar: 4.0,
    gpu: true,
};

/// Bytes of the pressure solve: once per substep (`setup`), then per iteration per unknown and per
/// cell.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PressureTraffic {
    /// Once per solve, per cell.
    pub setup_per_cell: f64,
    /// Once per solve, per unknown.
    pub setup_per_unknown: f64,
    /// Per iteration, per unknown.
    pub per_unknown: f64,
    /// Per iteration, per cell (kernels dispatched over the whole grid read the cell type there).
    pub per_cell: f64,
}

impl Layout {
    /// The pressure solve's traffic (see `crates/surge-cpu/src/pressure` and
    /// `crates/surge-gpu/src/passes/pressure.rs`).
    ///
    /// CPU (`f64` vectors over the unknown spans only, the matrix as four `f32` arrays):
    /// - setup: the system rebuilt from the cell types (`C·(1 + 16)`), a few vectors started
    ///   (`U·5·8`), for PCG the MIC(0) factor (`U·(16 + 8)`);
    /// - PCG iteration, per unknown: 21 vector accesses of 8 bytes (A·s: s, q; s·q: 2; x, r
    ///   updates: 6; MIC(0) forward and backward sweeps: r, y, y, z and the factor twice; z·r: 2;
    ///   new direction: 3) and the matrix three times (A·s and both sweeps, 16 bytes each):
    ///   `21·8 + 3·16 = 216`;
    /// - Jacobi or RBGS sweep, per unknown: right-hand side, old and new value, matrix:
    ///   `3·8 + 16 = 40`.
    /// - MGPCG iteration, per fine unknown: the CG part (A·s, the dots, x/r/s updates: 13 vector
    ///   accesses and the matrix once, `13·8 + 16 = 120`) plus one V-cycle: four RBGS sweeps
    ///   (`4·40`), the residual (`40`), restriction and prolongation (`8 + 16`), every coarser level
    ///   an eighth of the one above (`·8/7`): `120 + 224·8/7 = 376`; setup adds the hierarchy
    ///   (classes and Galerkin matrices of the coarse levels, `U·64`).
    ///
    /// GPU (`f32` vectors, the iterate compensated by a second `f32` word, coefficients derived from
    /// the cell types, every kernel dispatched over all cells):
    /// - setup: `U·16 + C·4`;
    /// - Jacobi-preconditioned CG iteration: per unknown 13 words (A·s: s, q; update: x and its low
    ///   word read and written, r read and written, s, q; direction: r, s read and written) = 52
    ///   bytes, per cell three cell-type reads = 12 bytes;
    /// - Jacobi sweep: right-hand side, old value and its low word, new value and its low word =
    ///   20 bytes per unknown, 4 per cell; RBGS: the same per unknown, 8 per cell (two half-sweeps).
    /// - MGPCG iteration (estimate until the GPU solver's kernels are counted): the CG iteration's
    ///   52 bytes plus a V-cycle of `f32` words (four sweeps of 20, residual 16, restriction 4,
    ///   prolongation 8, coarser levels `·8/7`): `52 + 108·8/7 ≈ 175` per unknown, 12 per cell.
    ///
    /// `Auto` counts as MGPCG; resolve it for the backend first ([`PressureSolver::on_gpu`],
    /// [`PressureSolver::on_cpu`]).
    pub fn pressure(&self, method: PressureSolver) -> PressureTraffic {
        if self.gpu {
            let (per_unknown, per_cell) = match method {
                PressureSolver::Pcg => (52.0, 12.0),
                PressureSolver::Jacobi => (20.0, 4.0),
                PressureSolver::Rbgs => (20.0, 8.0),
                PressureSolver::Mgpcg | PressureSolver::Auto => (175.0, 12.0),
            };
            PressureTraffic {
                setup_per_cell: 4.0,
                setup_per_unknown: 16.0,
                per_unknown,
                per_cell,
            }
        } else {
            let (setup_extra, per_unknown) = match method {
                PressureSolver::Pcg => (24.0, 216.0),
                PressureSolver::Mgpcg | PressureSolver::Auto => (64.0, 376.0),
                PressureSolver::Jacobi | PressureSolver::Rbgs => (0.0, 40.0),
            };
            PressureTraffic {
                setup_per_cell: 17.0,
                setup_per_unknown: 40.0 + setup_extra,
                per_unknown,
                per_cell: 0.0,
            }
        }
    }
}

/// What the model needs to know about a substep.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Counts {
    /// Particles.
    pub particles: f64,
    /// Cells.
    pub cells: f64,
    /// Faces of u, v and w.
    pub faces: f64,
    /// Faces on the domain walls.
    pub wall_faces: f64,
    /// Fluid cells (pressure unknowns).
    pub fluid_cells: f64,
    /// Extrapolation layers.
    pub layers: f64,
    /// Pressure iterations of the substep (a mean over the timed substeps).
    pub pressure_iterations: f64,
    /// The pressure solver.
    pub pressure: PressureSolver,
    /// Viscosity CG iterations of the substep (a mean; 0 for an inviscid liquid, which skips the
    /// pass).
    pub viscosity_iterations: f64,
    /// Whether the transfer is APIC (three more particle vectors in P2G and G2P).
    pub apic: bool,
}

impl Counts {
    /// The counts of `grid` with the rest given.
    pub fn of_grid(grid: &Grid) -> (f64, f64, f64) {
        let cells = grid.cell_count() as f64;
        let faces: usize = (0..3).map(|a| grid.face_count(a)).sum();
        let [nx, ny, nz] = grid.dims.map(|n| n as f64);
        let wall_faces = 2.0 * (ny * nz + nx * nz + nx * ny);
        (cells, faces as f64, wall_faces)
    }
}

/// Estimated bytes of pass `pass` (a name of `surge_cpu::PASSES` or `surge_gpu::GPU_PASSES`) in one
/// substep; 0 for a name the model does not know.
pub fn pass_bytes(layout: &Layout, n: &Counts, pass: &str) -> f64 {
    let (p, c, f) = (n.particles, n.cells, n.faces);
    let (v, t, b, s) = (layout.vector, layout.cell_type, layout.flag, layout.scalar);
    let affine = if n.apic { p * 3.0 * v } else { 0.0 };
    match pass {
        "advect" => p * 2.0 * v + f * 4.0,
        "bin" if layout.gpu => p * (v + 16.0) + c * 12.0,
        "bin" => p * (v + 12.0) + c * 12.0,
        "reorder" => p * (8.0 * v + 28.0) + 4.0 * affine,
        "p2g" => p * (2.0 * v + 4.0) + c * 4.0 + f * 8.0 + affine,
        "classify" => c * (4.0 + t),
        "save" => f * 8.0,
        "gravity" => f * 12.0,
        "viscosity" if n.viscosity_iterations <= 0.0 => 0.0,
        "viscosity" if layout.gpu => {
            f * (12.0 + t) + n.viscosity_iterations * 3.0 * n.fluid_cells * 52.0
        }
        "viscosity" => f * 65.0 + n.viscosity_iterations * n.fluid_cells * 216.0,
        "boundary" => c * t + n.wall_faces * 4.0,
        "divergence" => f * 4.0 + c * (t + s),
        "pressure" => {
            let method = if layout.gpu {
                n.pressure.on_gpu()
            } else {
                n.pressure.on_cpu(n.fluid_cells as usize)
            };
            let m = layout.pressure(method);
            c * m.setup_per_cell
                + n.fluid_cells * m.setup_per_unknown
                + n.pressure_iterations * (n.fluid_cells * m.per_unknown + c * m.per_cell)
        }
        "project" => f * (12.0 + b) + c * (2.0 * t + s),
        "extrapolate" => n.layers * f * (8.0 + 2.0 * b),
        "g2p" => p * 3.0 * v + f * 8.0 + affine,
        // A viscous scene's row carries the viscosity solve's 16 bytes too.
        "report" if n.viscosity_iterations > 0.0 => 48.0,
        "report" => 32.0,
        _ => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn counts() -> Counts {
        let grid = Grid::new([4, 3, 2], 0.1);
        let (cells, faces, wall_faces) = Counts::of_grid(&grid);
        Counts {
            particles: 100.0,
            cells,
            faces,
            wall_faces,
            fluid_cells: 10.0,
            layers: 3.0,
            pressure_iterations: 2.0,
            pressure: PressureSolver::Pcg,
            viscosity_iterations: 3.0,
            apic: false,
        }
    }

    #[test]
    fn grid_counts() {
        let n = counts();
        assert_eq!(n.cells, 24.0);
        // u 5·3·2 + v 4·4·2 + w 4·3·3.
        assert_eq!(n.faces, 30.0 + 32.0 + 36.0);
        // Two walls per axis: 3·2 + 4·2 + 4·3 faces each.
        assert_eq!(n.wall_faces, 2.0 * (6.0 + 8.0 + 12.0));
    }

    #[test]
    fn passes_follow_the_table() {
        let n = counts();
        assert_eq!(pass_bytes(&GPU, &n, "advect"), 100.0 * 32.0 + 98.0 * 4.0);
        assert_eq!(pass_bytes(&CPU, &n, "g2p"), 100.0 * 36.0 + 98.0 * 8.0);
        assert_eq!(pass_bytes(&GPU, &n, "extrapolate"), 3.0 * 98.0 * 16.0);
        // PCG on the CPU: setup 24·17 + 10·64, then 2 iterations of 10·216.
        assert_eq!(
            pass_bytes(&CPU, &n, "pressure"),
            24.0 * 17.0 + 10.0 * 64.0 + 2.0 * 10.0 * 216.0
        );
        // ... on the GPU: setup 24·4 + 10·16, then 2 iterations of 10·52 + 24·12.
        assert_eq!(
            pass_bytes(&GPU, &n, "pressure"),
            24.0 * 4.0 + 10.0 * 16.0 + 2.0 * (10.0 * 52.0 + 24.0 * 12.0)
        );
        let apic = Counts { apic: true, ..n };
        assert_eq!(
            pass_bytes(&GPU, &apic, "p2g") - pass_bytes(&GPU, &n, "p2g"),
            100.0 * 48.0
        );
        // Reorder: gather 4 + 2v + 4 read, 2v + 4 written; sorted 8; copy back 2·(2v + 4).
        assert_eq!(pass_bytes(&GPU, &n, "reorder"), 100.0 * (8.0 * 16.0 + 28.0));
        assert_eq!(
            pass_bytes(&GPU, &apic, "reorder") - pass_bytes(&GPU, &n, "reorder"),
            100.0 * 12.0 * 16.0
        );
        assert_eq!(pass_bytes(&GPU, &n, "no such pass"), 0.0);
        // Viscosity: nothing when inviscid.
        let inviscid = Counts {
            viscosity_iterations: 0.0,
            ..n
        };
        assert_eq!(pass_bytes(&CPU, &inviscid, "viscosity"), 0.0);
        assert_eq!(
            pass_bytes(&CPU, &n, "viscosity"),
            n.faces * 65.0 + 3.0 * 10.0 * 216.0
        );
    }

    #[test]
    fn every_pass_of_both_backends_has_a_model() {
        let n = counts();
        for pass in surge_cpu::PASSES {
            assert!(pass_bytes(&CPU, &n, pass) > 0.0, "{pass}");
        }
        for pass in surge_gpu::GPU_PASSES {
            assert!(pass_bytes(&GPU, &n, pass) > 0.0, "{pass}");
        }
    }
}
