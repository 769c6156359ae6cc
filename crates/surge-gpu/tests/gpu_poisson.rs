//! Manufactured-solution tests of the pressure solvers (docs/NUMERICS.md, "Validation cases", case
//! 1): on systems built from cell types, smooth modes that are exact eigenvectors of the cell-type
//! Laplacian, so the discrete solution — and hence its error against the continuous u — is known in
//! closed form. The GPU solvers (PCG, MGPCG, RBGS, and Jacobi at n = 8 and 16) and the CPU backend
//! (`surge_cpu::pressure::solve`, MIC(0)-PCG) are held to the same thresholds:
//!
//! - the measured max error `max_c |p_c − u_c|` over the fluid cells matches the closed form
//!   `|f_coef/λ_h − 1|·max_c |u_c|` within **1 %** at n = 8, 16 and 32 (at n = 32 the
//!   discretisation error is ~7.5e-4·max|u|, so the solver error must stay below ~7e-6·max|u|:
//!   negligible against the discretisation error);
//! - the convergence order `log(e_coarse/e_fine)/log(h_coarse/h_fine)` between successive n is
//!   **≥ 1.9**.
//!
//! Unlike docs/NUMERICS.md, "Validation cases", case 1 (Dirichlet on the cube's faces, ghost =
//! −interior), p = 0 sits at the centres of air cells, as the cell-type system has it; so the box's
//! spacing is h = 1/(n+1) between air centres (closed-form errors 9.7575e-3, 2.8144e-3, 7.5303e-4;
//! orders 1.955, 1.988) and the tank's Dirichlet level is half a cell above the top fluid centre
//! (1.1432e-2, 2.9276e-3, 7.3574e-4; orders 1.965, 1.992).
//!
//! # Scaling
//! Both backends solve `A·p = b` with A the unit (cell) Laplacian built from the cell types
//! (`PoissonSystem::from_cell_types`: diagonal = count of non-solid neighbours, fluid–fluid
//! couplings 1, an air neighbour holds p = 0, a solid one or the domain wall drops out), and b as
//! given (the GPU reads `scratch.rhs` as is: the divergence pass, not the solver, folds in the
//! physical scale). `−∇²u = f` discretised on spacing h is `A·u = h²·f`, so these tests write
//! `b = h²·f` and compare p directly with u.
//!
//! # Tolerance of the solves: 1e-6, or twice the f32 floor on the GPU
//! The stopping rule is `‖b − A·p‖∞ ≤ tol·‖b‖∞`. The CPU (f64) solves to **1e-6**. The GPU returns
//! f32 p, and even the exact discrete solution rounded to f32 has a relative residual (the *f32
//! floor*, [`Case::f32_floor`]) of about `diag·ulp(max|p|)/‖b‖∞`, and max|p|/‖b‖∞ = 1/(λ_h h²)
//! grows like n²: measured 3.4e-7, 1.7e-6, 9.5e-6 (box, n = 8, 16, 32) and 5.9e-7, 2.6e-6,
//! 1.4e-5 (tank). 1e-6 is below the floor from n = 16 on, where a GPU solve to 1e-6 can only end by
//! the stall rule (16 checks without progress, wasted iterations). So the GPU solves to
//! **max(1e-6, 2 × floor)** ([`Case::gpu_tolerance`]: 1e-6, 3.5e-6, 1.9e-5 for the box; 1.2e-6,
//! 5.2e-6, 2.8e-5 for the tank), and PCG, MGPCG and RBGS must *converge* to it.
//!
//! That is still accurate enough: the residual left at the floor is rounding noise, which A⁻¹
//! damps (high frequencies), and measured deviations of the GPU's error from the closed form stay
//! ≤ 0.1 % (RBGS, tank n = 16) against the 1 % allowed; at n = 32 they are ≤ 0.09 %, i.e.
//! solver errors ≤ 7e-7·max|u| against a discretisation error of 7.4e-4·max|u| (lavapipe).
//! (The worst-case bound `‖A⁻¹‖∞·tol·‖b‖∞ ≈ 0.056·3π²·tol·max|u|` would not guarantee that at
//! n = 32; the 1 % check is what shows that the remaining residual is not a smooth error.)
//!
//! GPU Jacobi on the tank does not reach 2 × floor: it plateaus at about 5–6 × the floor (2.8e-6
//! at n = 8, 1.5e-5 at n = 16 on lavapipe). A likely reason: its iteration matrix `I − D⁻¹A`
//! has eigenvalues near −1 as well as near +1 (the grid graph is bipartite), so the rounding
//! noise of every sweep decays as slowly as the smooth error and accumulates. Jacobi may therefore end by the stall
//! rule (before the cap) with the recomputed residual within [`STALL_FLOORS`] × the floor; its
//! error is still within 0.01 % of the closed form.
//!
//! The box mode is an eigenvector of A and the box's diagonal is 6 everywhere (every neighbour is
//! fluid or air), so Jacobi-PCG finds it in one CG step (the GPU reports its first check, 8
//! iterations); the tank's diagonal drops to 5, 4, 3 at the walls, so PCG iterates there.
//!
//! Run with `--nocapture` to see the errors, orders and iteration counts.

use std::f64::consts::PI;
use std::sync::{Mutex, OnceLock};

use surge_core::gpu::GpuParams;
use surge_core::{CellType, Grid, PressureSolver};
use surge_cpu::pressure::{PoissonSystem, SolveParams, SolverWorkspace, solve};
use surge_gpu::GpuContext;
use surge_gpu::buffers::{FieldBuffers, ScratchBuffers, Sizes};
use surge_gpu::passes::pressure::{
    PressureBindings, PressurePass, PressureReport, default_omega, read_report,
};
use surge_gpu::testing::{params_uniform, read, test_context};

/// Relative residual the solves are run to where the arithmetic allows it (the CPU always; the
/// GPU down to its f32 floor, see [`Case::gpu_tolerance`] and the module docs).
const TOLERANCE: f64 = 1e-6;
/// The GPU's tolerance is at least this multiple of the case's f32 floor.
const FLOOR_MARGIN: f64 = 2.0;
/// A GPU Jacobi solve stopped by the stall rule must be within this multiple of the f32 floor
/// (lavapipe: up to 5.9; headroom for adapters with other rounding, the error check is the test).
const STALL_FLOORS: f64 = 20.0;
/// The measured max error must equal the closed form within this fraction.
const ERROR_MATCH: f64 = 0.01;
/// Least convergence order between successive n.
const MIN_ORDER: f64 = 1.9;
/// Grid sizes of the convergence study.
const SIZES: [usize; 3] = [8, 16, 32];

/// One device and one compiled pass for every test of this file (compiling the pipelines is what
/// costs on lavapipe).
fn gpu() -> Option<&'static (GpuContext, PressurePass)> {
    static GPU: OnceLock<Option<(GpuContext, PressurePass)>> = OnceLock::new();
    GPU.get_or_init(|| {
        test_context().map(|ctx| {
            let pass = PressurePass::new(&ctx.device);
            (ctx, pass)
        })
    })
    .as_ref()
}

fn count(dims: [usize; 3]) -> usize {
    dims[0] * dims[1] * dims[2]
}

/// (i, j, k) of flat cell index `c` (x fastest).
fn ijk(dims: [usize; 3], c: usize) -> (usize, usize, usize) {
    (
        c % dims[0],
        (c / dims[0]) % dims[1],
        c / (dims[0] * dims[1]),
    )
}

/// One manufactured problem at one resolution.
struct Case {
    /// "box" or "tank".
    name: &'static str,
    /// Fluid cells per axis.
    n: usize,
    /// Mesh spacing relative to the domain (what the order is measured in).
    h: f64,
    dims: [usize; 3],
    types: Vec<CellType>,
    /// The continuous solution at the cell centres (0 off the fluid cells).
    u: Vec<f64>,
    /// `b = h²·f` in f32, as the GPU reads it.
    rhs: Vec<f32>,
    /// The exact discrete solution, `(f_coef/λ_h)·u`.
    discrete: Vec<f64>,
    /// The closed-form max error of the discrete solution against u:
    /// `|f_coef/λ_h − 1|·max|u|`.
    predicted: f64,
}

/// The two eigenvalues of a mode u (units 1/length²).
struct Eigen {
    /// Of the continuous operator: `f = −∇²u = f_coef·u`.
    f_coef: f64,
    /// Of the discrete cell-type Laplacian divided by h²: `A·u = h²·λ_h·u`.
    lambda_h: f64,
}

impl Case {
    /// Builds the case from the cell types, u at every fluid cell (grid indices i, j, k) and the
    /// mode's two eigenvalues.
    fn new(
        name: &'static str,
        (n, h, dims): (usize, f64, [usize; 3]),
        types: Vec<CellType>,
        u_at: impl Fn(usize, usize, usize) -> f64,
        Eigen { f_coef, lambda_h }: Eigen,
    ) -> Self {
        let u: Vec<f64> = (0..count(dims))
            .map(|c| {
                let (i, j, k) = ijk(dims, c);
                if types[c] == CellType::Fluid {
                    u_at(i, j, k)
                } else {
                    0.0
                }
            })
            .collect();
        let rhs = u.iter().map(|&v| (h * h * f_coef * v) as f32).collect();
        let ratio = f_coef / lambda_h;
        let discrete = u.iter().map(|&v| ratio * v).collect();
        let max_u = u.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        Self {
            name,
            n,
            h,
            dims,
            types,
            u,
            rhs,
            discrete,
            predicted: (ratio - 1.0).abs() * max_u,
        }
    }

    /// `max_c |p_c − u_c|` over the fluid cells.
    fn error(&self, p: impl Fn(usize) -> f64) -> f64 {
        (0..self.u.len())
            .filter(|&c| self.types[c] == CellType::Fluid)
            .fold(0.0f64, |m, c| m.max((p(c) - self.u[c]).abs()))
    }

    fn system(&self) -> PoissonSystem {
        PoissonSystem::from_cell_types(&Grid::new(self.dims, 0.1), &self.types)
    }

    /// `‖b − A·p‖∞ / ‖b‖∞` over the unknowns, in f64, with b the f32 rhs the solvers see.
    fn residual(&self, p: &[f64]) -> f64 {
        let sys = self.system();
        let mut ap = vec![0.0; sys.len()];
        sys.apply(p, &mut ap);
        let (mut r, mut bn) = (0.0f64, 0.0f64);
        for c in (0..sys.len()).filter(|&c| sys.diag[c] != 0.0) {
            let b = f64::from(self.rhs[c]);
            r = r.max((b - ap[c]).abs());
            bn = bn.max(b.abs());
        }
        r / bn
    }

    /// The f32 floor: the relative residual of the exact discrete solution rounded to f32.
    fn f32_floor(&self) -> f64 {
        let p: Vec<f64> = self.discrete.iter().map(|&v| f64::from(v as f32)).collect();
        self.residual(&p)
    }

    /// The GPU's tolerance: [`TOLERANCE`], or [`FLOOR_MARGIN`] × the f32 floor where that is
    /// larger (n ≥ 16 here).
    fn gpu_tolerance(&self) -> f64 {
        TOLERANCE.max(FLOOR_MARGIN * self.f32_floor())
    }
}

/// Dirichlet box: n³ fluid cells inside a one-cell ring of air, grid (n+2)³, p = 0 at the air
/// centres. With x measured from the first air centre (grid index i at x = i·h), the air centres
/// sit at x = 0 and x = L = (n+1)·h; we take L = 1, h = 1/(n+1).
///
/// u = Π_d sin(π x_d) vanishes at every air centre, so the air rows' p = 0 is exactly u's value
/// there and the fluid rows are the plain 7-point stencil. In 1D,
/// `2 sin(πx) − sin(π(x−h)) − sin(π(x+h)) = (2 − 2 cos πh)·sin(πx) = 4 sin²(πh/2)·sin(πx)`, so u is
/// an eigenvector with λ_h = 3·4 sin²(πh/2)/h², while −∇²u = 3π²·u.
fn dirichlet_box(n: usize) -> Case {
    let dims = [n + 2; 3];
    let h = 1.0 / (n + 1) as f64;
    let inside = |i: usize| (1..=n).contains(&i);
    let types = (0..count(dims))
        .map(|c| {
            let (i, j, k) = ijk(dims, c);
            if inside(i) && inside(j) && inside(k) {
                CellType::Fluid
            } else {
                CellType::Air
            }
        })
        .collect();
    let s = |i: usize| (PI * i as f64 * h).sin();
    let lambda_h = 12.0 * (PI * h / 2.0).sin().powi(2) / (h * h);
    Case::new(
        "box",
        (n, h, dims),
        types,
        |i, j, k| s(i) * s(j) * s(k),
        Eigen {
            f_coef: 3.0 * PI * PI,
            lambda_h,
        },
    )
}

/// Tank, **y up**: grid n×(n+1)×n, the top y layer (j = n) air, the rest fluid; the domain
/// walls (outside the grid) are solid: Neumann on x = 0, 1, z = 0, 1 and the bottom y = 0.
/// h = 1/n; cell centres x = (i+½)h, z = (k+½)h, y = (j+½)h from the bottom wall; the air
/// centres are at y = L = (n+½)h = 1 + h/2, where p = 0.
///
/// u = cos πx · cos πz · cos(πy/(2L)).
///
/// Derivation that u is an exact eigenvector of the cell-type Laplacian:
/// - x (and z): an interior row gives `2u_i − u_{i−1} − u_{i+1} = (2 − 2cos πh)·u_i`. At the wall
///   row i = 0 the solid neighbour drops out: `u_0 − u_1`. The mirror ghost x_{−1} = −h/2 has
///   cos(−πh/2) = cos(πh/2) = u_0 (cos is even about x = 0), so `u_0 − u_1 = 2u_0 − u_{−1} − u_1`,
///   the interior formula; likewise at i = n−1, since cos(π(1 + a)) = cos(π(1 − a)). So the
///   factor is `4 sin²(πh/2)` per horizontal axis.
/// - y: with k = π/(2L), interior rows give `(2 − 2cos kh)·u_j`; the bottom row mirrors about
///   y = 0 as above (cos even); the top fluid row j = n−1 has the air cell j = n as an open
///   neighbour holding 0 (diag counts it, no coupling): `2u_{n−1} − u_{n−2} − 0`, the interior
///   formula because u_n = cos(kL) = cos(π/2) = 0. Factor `4 sin²(kh/2) = 4 sin²(πh/(4L))`.
///
/// So λ_h = (4/h²)(2 sin²(πh/2) + sin²(πh/(4L))), while −∇²u = (2π² + π²/(4L²))·u.
fn tank(n: usize) -> Case {
    let dims = [n, n + 1, n];
    let h = 1.0 / n as f64;
    let l = (n as f64 + 0.5) * h;
    let types = (0..count(dims))
        .map(|c| {
            if ijk(dims, c).1 == n {
                CellType::Air
            } else {
                CellType::Fluid
            }
        })
        .collect();
    let centre = |i: usize| (i as f64 + 0.5) * h;
    let u = |i, j, k| {
        (PI * centre(i)).cos() * (PI * centre(k)).cos() * (PI * centre(j) / (2.0 * l)).cos()
    };
    let lambda_h =
        4.0 / (h * h) * (2.0 * (PI * h / 2.0).sin().powi(2) + (PI * h / (4.0 * l)).sin().powi(2));
    Case::new(
        "tank",
        (n, h, dims),
        types,
        u,
        Eigen {
            f_coef: 2.0 * PI * PI + PI * PI / (4.0 * l * l),
            lambda_h,
        },
    )
}

/// The case's buffers on the GPU, bound once.
struct Problem {
    field: FieldBuffers,
    scratch: ScratchBuffers,
    bindings: PressureBindings,
}

impl Problem {
    fn new(gpu: &(GpuContext, PressurePass), case: &Case) -> Self {
        let (ctx, pass) = gpu;
        let dims = case.dims;
        let sizes = Sizes::new(&Grid::new(dims, 0.1), 1);
        let field = FieldBuffers::new(&ctx.device, &sizes);
        let scratch = ScratchBuffers::new(&ctx.device, &sizes);
        let params = GpuParams {
            dims: [
                dims[0] as u32,
                dims[1] as u32,
                dims[2] as u32,
                count(dims) as u32,
            ],
            ..Default::default()
        };
        let params = params_uniform(&ctx.device, &ctx.queue, &params);
        let codes: Vec<u32> = case.types.iter().map(|&t| t as u32).collect();
        ctx.queue
            .write_buffer(&field.cell_type, 0, bytemuck::cast_slice(&codes));
        ctx.queue
            .write_buffer(&scratch.rhs, 0, bytemuck::cast_slice(&case.rhs));
        let bindings = pass.bind(&ctx.device, &params, &field, &scratch);
        Self {
            field,
            scratch,
            bindings,
        }
    }

    /// Solves from p = 0 to `tolerance` with at most `cap` iterations; returns (p, report, wall
    /// seconds of the solve and its readback).
    fn solve(
        &self,
        gpu: &(GpuContext, PressurePass),
        case: &Case,
        method: PressureSolver,
        tolerance: f64,
        cap: u32,
    ) -> (Vec<f32>, PressureReport, f64) {
        let (ctx, pass) = gpu;
        // The method is a setting of the shared pass: one solve at a time across the tests.
        static SOLVING: Mutex<()> = Mutex::new(());
        let _one = SOLVING.lock().unwrap_or_else(|e| e.into_inner());
        let start = std::time::Instant::now();
        let n = count(case.dims);
        ctx.queue.write_buffer(
            &self.field.pressure,
            0,
            bytemuck::cast_slice(&vec![0.0f32; n]),
        );
        pass.set_solver(
            &ctx.queue,
            method,
            tolerance as f32,
            default_omega(case.dims),
        )
        .expect("a GPU pressure method");
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        pass.record(&mut encoder, &self.bindings, cap, n as u32);
        ctx.queue.submit([encoder.finish()]);
        let p = read(&ctx.device, &ctx.queue, &self.field.pressure, n).expect("read p");
        let report = read_report(&ctx.device, &ctx.queue, &self.scratch).expect("read report");
        (p, report, start.elapsed().as_secs_f64())
    }
}

/// One solver's errors over [`SIZES`].
struct Study {
    label: String,
    errors: Vec<f64>,
}

/// Asserts the measured error against the closed form (1 %).
fn check_error(case: &Case, label: &str, error: f64) {
    let mismatch = (error - case.predicted).abs() / case.predicted;
    assert!(
        mismatch <= ERROR_MATCH,
        "{label} {} n = {}: max error {error:.6e}, closed form {:.6e} ({:.2} % off)",
        case.name,
        case.n,
        case.predicted,
        100.0 * mismatch
    );
}

/// Asserts the order `log(e_coarse/e_fine)/log(h_coarse/h_fine)` between successive sizes of
/// each study (errors at the sizes `cases`), and prints it.
fn check_orders(cases: &[&Case], studies: &[Study]) {
    for s in studies {
        let orders: Vec<f64> = (1..cases.len())
            .map(|t| (s.errors[t - 1] / s.errors[t]).ln() / (cases[t - 1].h / cases[t].h).ln())
            .collect();
        eprintln!("{} {}: orders {orders:.3?}", cases[0].name, s.label);
        for (t, &order) in orders.iter().enumerate() {
            assert!(
                order >= MIN_ORDER,
                "{} {}: order {order:.3} between n = {} and {} (errors {:?})",
                cases[0].name,
                s.label,
                cases[t].n,
                cases[t + 1].n,
                s.errors
            );
        }
    }
}

/// Runs every solver on every size of `make` and checks errors and orders. `caps` gives the GPU
/// iteration cap per method and size (`None`: method not run at that size). The caps are 2–4×
/// what lavapipe needs: iterations recorded past convergence still cost their (empty)
/// dispatches, which is most of this file's run time if the caps are generous.
fn convergence_study(make: fn(usize) -> Case, caps: &[(PressureSolver, [Option<u32>; 3])]) {
    let cases: Vec<Case> = SIZES.iter().map(|&n| make(n)).collect();
    let name = cases[0].name;
    let closed: Vec<f64> = cases.iter().map(|c| c.predicted).collect();
    eprintln!(
        "{name}: closed-form max errors {:?}",
        closed
            .iter()
            .map(|e| format!("{e:.4e}"))
            .collect::<Vec<_>>()
    );
    let mut studies = vec![Study {
        label: "closed form".into(),
        errors: closed,
    }];

    // CPU, f64, MIC(0)-PCG: the same tolerance and thresholds.
    let mut cpu = Study {
        label: "CPU Pcg".into(),
        errors: Vec::new(),
    };
    for case in &cases {
        let b: Vec<f64> = case.rhs.iter().map(|&v| f64::from(v)).collect();
        let mut p = vec![0.0; b.len()];
        let params = SolveParams {
            method: PressureSolver::Pcg,
            tolerance: TOLERANCE,
            max_iterations: 10_000,
            sor_omega: None,
        };
        let report = solve(
            &case.system(),
            &b,
            &mut p,
            &params,
            &mut SolverWorkspace::default(),
        );
        let error = case.error(|c| p[c]);
        eprintln!(
            "{name} n = {:2} CPU Pcg: {} iterations, residual {:.2e}; max error {error:.6e} \
             (closed form {:.6e})",
            case.n, report.iterations, report.residual, case.predicted
        );
        assert!(report.converged, "{name} n = {} CPU: {report:?}", case.n);
        check_error(case, "CPU Pcg", error);
        cpu.errors.push(error);
    }
    studies.push(cpu);

    if let Some(gpu) = gpu() {
        let problems: Vec<Problem> = cases.iter().map(|c| Problem::new(gpu, c)).collect();
        for &(method, method_caps) in caps {
            let mut study = Study {
                label: format!("GPU {method:?}"),
                errors: Vec::new(),
            };
            for ((case, problem), cap) in cases.iter().zip(&problems).zip(method_caps) {
                let Some(cap) = cap else { continue };
                let tolerance = case.gpu_tolerance();
                let (p, report, seconds) = problem.solve(gpu, case, method, tolerance, cap);
                let p: Vec<f64> = p.iter().map(|&v| f64::from(v)).collect();
                let error = case.error(|c| p[c]);
                let recomputed = case.residual(&p);
                let floor = case.f32_floor();
                eprintln!(
                    "{name} n = {:2} GPU {method:?} to {tolerance:.1e}: {report:?} in \
                     {seconds:.2} s; residual recomputed {recomputed:.2e} (f32 floor \
                     {floor:.2e}); max error {error:.6e} (closed form {:.6e})",
                    case.n, case.predicted
                );
                // PCG, MGPCG and RBGS must converge; Jacobi may instead stop by the stall rule (before
                // the cap) within STALL_FLOORS × the floor (see the module docs).
                let stalled_near_floor =
                    recomputed <= STALL_FLOORS * floor && report.iterations < cap;
                assert!(
                    report.converged || (method == PressureSolver::Jacobi && stalled_near_floor),
                    "{name} n = {} GPU {method:?}: {report:?}, recomputed residual \
                     {recomputed:e}, f32 floor {floor:e}",
                    case.n
                );
                // The report is that of the returned p (2 % for the f32 evaluation).
                assert!(
                    (f64::from(report.residual) - recomputed).abs() <= 0.02 * recomputed,
                    "{name} n = {} GPU {method:?}: reported {report:?}, recomputed {recomputed:e}",
                    case.n
                );
                check_error(case, &study.label, error);
                study.errors.push(error);
            }
            if study.errors.len() == cases.len() {
                studies.push(study);
            } else {
                // Fewer sizes (Jacobi): the orders of the sizes it ran.
                let ran: Vec<&Case> = cases
                    .iter()
                    .zip(method_caps)
                    .filter_map(|(c, cap)| cap.map(|_| c))
                    .collect();
                check_orders(&ran, std::slice::from_ref(&study));
            }
        }
    }
    check_orders(&cases.iter().collect::<Vec<_>>(), &studies);
}

/// Dirichlet box, n = 8, 16, 32: GPU PCG, MGPCG, RBGS (and Jacobi at 8, 16) and the CPU's PCG match the
/// closed-form error within 1 % and converge at order ≥ 1.9.
#[test]
fn dirichlet_box_converges_at_second_order() {
    convergence_study(
        dirichlet_box,
        &[
            (PressureSolver::Pcg, [Some(100), Some(100), Some(100)]),
            (PressureSolver::Mgpcg, [Some(40), Some(40), Some(40)]),
            (PressureSolver::Rbgs, [Some(200), Some(200), Some(300)]),
            (PressureSolver::Jacobi, [Some(800), Some(2400), None]),
        ],
    );
}

/// Tank (y up), n = 8, 16, 32: same solvers and thresholds as the box.
#[test]
fn tank_converges_at_second_order() {
    convergence_study(
        tank,
        &[
            (PressureSolver::Pcg, [Some(200), Some(200), Some(300)]),
            (PressureSolver::Mgpcg, [Some(40), Some(40), Some(40)]),
            (PressureSolver::Rbgs, [Some(400), Some(400), Some(400)]),
            (PressureSolver::Jacobi, [Some(4000), Some(6000), None]),
        ],
    );
}
