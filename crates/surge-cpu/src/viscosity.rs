//! Pass 6b: implicit viscosity (after gravity in pass 6, docs/ARCHITECTURE.md, "The step").
//!
//! Backward Euler diffusion of the face velocities (Bridson 2015, §10.1; the "simple" form of
//! Batty & Bridson 2008):
//!
//! ```text
//! (I − νΔt·∇²) u* = u        per velocity component, on its own MAC face lattice
//! ```
//!
//! with the 7-point Laplacian of the face lattice, `α = νΔt/Δx²` per neighbour. Being implicit it is
//! stable for any `α`: honey (ν ≈ 1 m²/s) runs at the CFL step, where explicit diffusion would need
//! `α ≤ 1/6`.
//!
//! # Unknowns and boundary conditions
//! The unknowns of component `a` are its faces that are not solid faces (domain walls, faces next
//! to a solid cell: [`crate::boundary::is_solid_face`]) and touch at least one FLUID cell. Each of a
//! face's six lattice neighbours enters row `f` as
//! - another unknown: diagonal `+α`, coupling `α`;
//! - a solid face (the wall normal to `a`, or the side of a solid cell): Dirichlet at that face,
//!   `u = u_solid·n` (0: solids are static today), diagonal `+α`;
//! - across a wall tangential to `a` (outside the lattice, or a face buried between two solid
//!   cells; the wall lies half a cell away): with [`WallSlip::NoSlip`] the mirror ghost `−u_f`,
//!   diagonal `+2α`; with [`WallSlip::FreeSlip`] the ghost `+u_f`, nothing;
//! - any other face (air on both sides): Neumann (zero gradient across the free surface), nothing.
//!
//! Faces that are not unknowns keep their value (the boundary pass and the extrapolation set them
//! later). The matrix is `I` plus a weighted graph Laplacian: symmetric positive definite whatever
//! the cell types, so each component is solved by MIC(0)-preconditioned CG in `f64`
//! ([`crate::pressure::solve_definite`], with its fixed-order chunked reductions: the result does not
//! depend on the thread count), warm-started from `u`, to `‖r‖∞ ≤ tolerance·‖u‖∞`.
//!
//! # What this leaves out
//! The stress of a Newtonian liquid is `ν(∇u + ∇uᵀ)`. For constant ν and a divergence-free field
//! its divergence is `ν∇²u` in the interior, which is what is solved here, so the three components
//! decouple. They couple again at the free surface, where the traction-free condition
//! `(∇u + ∇uᵀ)·n = 0` holds the cross terms `∂u_n/∂t` that this form replaces by `∂u/∂n = 0` per
//! component. The full variational form (Batty & Bridson 2008: stresses on cell centres and edges,
//! volume-weighted) keeps them; without them a viscous free surface resists shear but not
//! rotation, so viscous ropes buckle and coil less readily than in reality (their paper's point),
//! while spreading, damping and the decay of interior flows (tested against analytic rates) are
//! right. That is the trade taken here: one small decoupled solve that the GPU can run too.

use rayon::prelude::*;
use surge_core::{CellType, Grid, PressureSolver, WallSlip};

use crate::field::FaceArrays;
use crate::pressure::{PoissonSystem, SolveParams, SolverWorkspace, solve_definite};

/// Settings of one viscosity solve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViscositySettings {
    /// Kinematic viscosity ν, m²/s (> 0; the pass is skipped at 0).
    pub viscosity: f64,
    /// Time step Δt, seconds.
    pub dt: f64,
    /// Tangential condition at the walls and solid cells.
    pub walls: WallSlip,
    /// Stop once `‖r‖∞ ≤ tolerance·‖u‖∞` (per component).
    pub tolerance: f64,
    /// CG iteration cap per component.
    pub max_iterations: u32,
}

/// Outcome of one viscosity pass.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ViscosityReport {
    /// CG iterations, summed over the three components.
    pub iterations: u32,
    /// Largest final relative residual of the three solves.
    pub residual: f64,
    /// Whether every component reached the tolerance.
    pub converged: bool,
}

/// Work arrays of the viscosity pass (part of the scratch set), reused from substep to substep.
#[derive(Clone, Debug, Default)]
pub struct ViscosityScratch {
    /// Kind of every face of the component being solved ([`FaceKind`] as `u8`).
    kinds: Vec<u8>,
    /// The system of the component being solved, on its face lattice.
    system: PoissonSystem,
    /// Right-hand side: the velocity before diffusion on the unknowns, m/s.
    rhs: Vec<f64>,
    /// The solution, m/s.
    x: Vec<f64>,
    /// CG work vectors.
    work: SolverWorkspace,
}

/// What a face is to the viscosity system.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
enum FaceKind {
    /// An unknown: not solid, next to a fluid cell.
    Unknown = 0,
    /// A solid face with a known velocity: a domain wall normal to the component, or between a
    /// solid and a non-solid cell.
    Solid = 1,
    /// Between two solid cells: inside a solid, the wall lies half a cell from its neighbours.
    Buried = 2,
    /// Anything else (air on both sides): Neumann.
    Free = 3,
}

/// The kind of face `f` of component `axis` (see [`FaceKind`]).
fn face_kind(grid: &Grid, cell_type: &[CellType], axis: usize, f: [usize; 3]) -> FaceKind {
    let n = f[axis];
    let cell = |c: [usize; 3]| cell_type[grid.cell_index(c[0], c[1], c[2])];
    let lo = (n > 0).then(|| {
        let mut c = f;
        c[axis] -= 1;
        cell(c)
    });
    let hi = (n < grid.dims[axis]).then(|| cell(f));
    // Outside the domain counts as solid.
    let solid = |t: Option<CellType>| t.is_none_or(|t| t == CellType::Solid);
    match (solid(lo), solid(hi)) {
        (true, true) if lo.is_some() && hi.is_some() => FaceKind::Buried,
        (true, _) | (_, true) => FaceKind::Solid,
        _ if lo == Some(CellType::Fluid) || hi == Some(CellType::Fluid) => FaceKind::Unknown,
        _ => FaceKind::Free,
    }
}

/// Diffuses `velocity` implicitly over one step (see the module docs): every unknown face of each
/// component is replaced by the solution of `(I − νΔt∇²) u* = u`. With `viscosity <= 0` nothing
/// happens.
///
/// # Panics
/// If `cell_type` or `velocity` do not match `grid`.
pub fn apply_viscosity(
    grid: &Grid,
    cell_type: &[CellType],
    settings: &ViscositySettings,
    velocity: &mut FaceArrays,
    scratch: &mut ViscosityScratch,
) -> ViscosityReport {
    let mut report = ViscosityReport {
        converged: true,
        ..Default::default()
    };
    if settings.viscosity <= 0.0 {
        return report;
    }
    assert_eq!(
        cell_type.len(),
        grid.cell_count(),
        "cell_type does not match the grid"
    );
    let dx = f64::from(grid.dx);
    let alpha = settings.viscosity * settings.dt / (dx * dx);
    let params = SolveParams {
        method: PressureSolver::Pcg,
        tolerance: settings.tolerance,
        max_iterations: settings.max_iterations,
        sor_omega: None,
    };
    for (axis, u) in velocity.iter_mut().enumerate() {
        assert_eq!(
            u.len(),
            grid.face_count(axis),
            "face array {axis} does not match the grid"
        );
        build_system(grid, cell_type, axis, alpha, settings.walls, scratch);
        let ViscosityScratch {
            kinds,
            system,
            rhs,
            x,
            work,
        } = scratch;
        rhs.clear();
        rhs.par_extend(u.par_iter().zip(kinds.par_iter()).map(|(&v, &k)| {
            if k == FaceKind::Unknown as u8 {
                f64::from(v)
            } else {
                0.0
            }
        }));
        x.clone_from(rhs);
        let r = solve_definite(system, rhs, x, &params, work);
        report.iterations += r.iterations;
        report.residual = crate::pressure::nan_max(report.residual, r.residual);
        report.converged &= r.converged;
        u.par_iter_mut()
            .zip(kinds.par_iter())
            .zip(x.par_iter())
            .for_each(|((v, &k), &s)| {
                if k == FaceKind::Unknown as u8 {
                    *v = s as f32;
                }
            });
    }
    report
}

/// Classifies the faces of component `axis` and builds its system into `scratch`.
fn build_system(
    grid: &Grid,
    cell_type: &[CellType],
    axis: usize,
    alpha: f64,
    walls: WallSlip,
    scratch: &mut ViscosityScratch,
) {
    let fd = grid.face_dims(axis);
    let n = fd[0] * fd[1] * fd[2];
    let slab = fd[0] * fd[1];
    let kinds = &mut scratch.kinds;
    kinds.resize(n, 0);
    kinds.par_chunks_mut(slab).enumerate().for_each(|(k, out)| {
        for j in 0..fd[1] {
            for i in 0..fd[0] {
                out[i + fd[0] * j] = face_kind(grid, cell_type, axis, [i, j, k]) as u8;
            }
        }
    });
    let kinds = &scratch.kinds;
    let sys = &mut scratch.system;
    sys.dims = fd;
    for v in [
        &mut sys.diag,
        &mut sys.plus_x,
        &mut sys.plus_y,
        &mut sys.plus_z,
    ] {
        v.resize(n, 0.0);
    }
    // Weight of a tangential wall half a cell away (the mirror ghost −u of no slip doubles it).
    let wall = match walls {
        WallSlip::NoSlip => 2.0 * alpha,
        WallSlip::FreeSlip => 0.0,
    };
    let unknown = FaceKind::Unknown as u8;
    sys.diag
        .par_chunks_mut(slab)
        .zip(sys.plus_x.par_chunks_mut(slab))
        .zip(sys.plus_y.par_chunks_mut(slab))
        .zip(sys.plus_z.par_chunks_mut(slab))
        .enumerate()
        .for_each(|(k, (((diag, px), py), pz))| {
            for j in 0..fd[1] {
                for i in 0..fd[0] {
                    let l = i + fd[0] * j;
                    let f = l + slab * k;
                    let (mut d, mut plus) = (0.0f64, [0.0f32; 3]);
                    if kinds[f] == unknown {
                        d = 1.0;
                        let p = [i, j, k];
                        let stride = [1, fd[0], slab];
                        for b in 0..3 {
                            for up in [false, true] {
                                let inside = if up { p[b] + 1 < fd[b] } else { p[b] > 0 };
                                if !inside {
                                    // Only tangential neighbours can leave the lattice: the
                                    // normal ones of an unknown are at worst the wall faces.
                                    d += wall;
                                    continue;
                                }
                                let g = if up { f + stride[b] } else { f - stride[b] };
                                match kinds[g] {
                                    x if x == unknown => {
                                        d += alpha;
                                        if up {
                                            plus[b] = alpha as f32;
                                        }
                                    }
                                    x if x == FaceKind::Solid as u8 => d += alpha,
                                    x if x == FaceKind::Buried as u8 => d += wall,
                                    _ => {}
                                }
                            }
                        }
                    }
                    diag[l] = d as f32;
                    px[l] = plus[0];
                    py[l] = plus[1];
                    pz[l] = plus[2];
                }
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A face between two fluid cells in the middle of a fluid box sees six unknown neighbours; a
    /// u face next to the floor sees the floor as a no-slip wall half a cell below it.
    #[test]
    fn rows_follow_the_boundary_rules() {
        let grid = Grid::new([4, 4, 3], 0.1);
        let types = vec![CellType::Fluid; grid.cell_count()];
        let alpha = 0.5;
        let mut s = ViscosityScratch::default();
        build_system(&grid, &types, 0, alpha, WallSlip::NoSlip, &mut s);
        let fd = grid.face_dims(0);
        let at = |i: usize, j: usize, k: usize| i + fd[0] * (j + fd[1] * k);
        // Interior u face (2, 1, 1): 6 unknown neighbours.
        assert_eq!(s.system.diag[at(2, 1, 1)], (1.0 + 6.0 * alpha) as f32);
        // u face (1, 0, 1): −x neighbour is the wall face (Dirichlet, α), −y is the floor (2α).
        assert_eq!(
            s.system.diag[at(1, 0, 1)],
            (1.0 + 4.0 * alpha + alpha + 2.0 * alpha) as f32
        );
        // Wall faces are not unknowns.
        assert_eq!(s.system.diag[at(0, 1, 1)], 0.0);
        build_system(&grid, &types, 0, alpha, WallSlip::FreeSlip, &mut s);
        assert_eq!(
            s.system.diag[at(1, 0, 1)],
            (1.0 + 4.0 * alpha + alpha) as f32
        );
    }

    /// The discrete shear mode u = sin(k(j+½)Δx) between no-slip walls is an eigenvector of the
    /// system: one solve scales it by 1/(1 + α·4 sin²(kΔx/2)) exactly (to the tolerance).
    #[test]
    fn a_wall_bounded_shear_mode_decays_by_the_discrete_factor() {
        let (nx, ny, nz) = (3, 16, 1);
        let grid = Grid::new([nx, ny, nz], 0.1);
        let types = vec![CellType::Fluid; grid.cell_count()];
        let k = std::f64::consts::PI / (ny as f64 * 0.1);
        let mut vel = crate::field::face_arrays(&grid);
        let fd = grid.face_dims(0);
        let mode = |j: usize| (k * (j as f64 + 0.5) * 0.1).sin();
        for j in 0..ny {
            for i in 1..nx {
                vel[0][i + fd[0] * j] = mode(j) as f32;
            }
        }
        let settings = ViscositySettings {
            viscosity: 0.01,
            dt: 0.5,
            walls: WallSlip::NoSlip,
            tolerance: 1e-10,
            max_iterations: 200,
        };
        let mut s = ViscosityScratch::default();
        let rep = apply_viscosity(&grid, &types, &settings, &mut vel, &mut s);
        assert!(rep.converged, "{rep:?}");
        // x: the two unknown columns i = 1, 2 each have one wall neighbour (Dirichlet 0) and one
        // unknown neighbour of equal value, α·u in all; z: nz = 1, two no-slip walls, 2·2α·u.
        let alpha = 0.01 * 0.5 / 0.01;
        let lambda_y = 4.0 * (k * 0.1 / 2.0).sin().powi(2);
        let factor = 1.0 / (1.0 + alpha * (lambda_y + 1.0 + 4.0));
        for j in 0..ny {
            for i in 1..nx {
                let got = f64::from(vel[0][i + fd[0] * j]);
                let want = factor * mode(j);
                assert!((got - want).abs() < 1e-6, "j = {j}: {got} vs {want}");
            }
        }
    }
}
