//! The GPU pressure solvers (Jacobi, RBGS, Jacobi-PCG) against their CPU twin `surge_cpu::pressure`
//! on systems built from cell types, on the adapter wgpu finds (lavapipe in CI).
//!
//! Tolerances, and why:
//! - The GPU solves in f32, the CPU in f64. The CPU reference is solved to a relative residual of
//!   1e-10 (its own error is then negligible), the GPU to 1e-5. A residual of 1e-5·‖b‖∞ leaves an
//!   error of order 1e-5·max|p| for these small, well-conditioned systems; the solutions must agree
//!   within **1e-4 relative to max|p|** (brief: 10× headroom over the tolerance for f32 and the
//!   conditioning).
//! - The GPU's reported residual must be ≤ the tolerance, and the residual recomputed on the CPU in
//!   f64 from the GPU's f32 p within **2e-5** (the f32 representation of p alone adds about
//!   `diag·ε·max|p|/‖b‖∞`, a few 1e-6 here).
//! - Repeated solves must be **bit-identical** (fixed reduction trees, no float atomics).

use std::sync::{Mutex, OnceLock};

use surge_core::gpu::GpuParams;
use surge_core::{CellType, Grid, PressureSolver};
use surge_cpu::pressure::{PoissonSystem, SolveParams, SolverWorkspace, solve};
use surge_gpu::GpuContext;
use surge_gpu::buffers::{FieldBuffers, ScratchBuffers, Sizes};
use surge_gpu::passes::pressure::{
    CHECK_INTERVAL, PressurePass, PressureReport, SolverUniform, default_omega, read_report,
};
use surge_gpu::testing::{params_uniform, read, test_context};

const TOLERANCE: f32 = 1e-5;

/// One device and one compiled pass for every test of this file (compiling the ~25 pipelines is
/// what costs on lavapipe).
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

/// splitmix64: reproducible test data.
fn hash(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Uniform in [−1, 1).
fn signed_unit(x: u64) -> f32 {
    ((hash(x) >> 11) as f64 / (1u64 << 52) as f64 - 1.0) as f32
}

fn count(dims: [usize; 3]) -> usize {
    dims[0] * dims[1] * dims[2]
}

/// Random cell types (about 55 % fluid, 25 % air, 20 % solid), then every fluid region that does
/// not touch air gets one of its cells turned to air, so the system is non-singular.
fn random_types(dims: [usize; 3], seed: u64) -> Vec<CellType> {
    let n = count(dims);
    let mut t: Vec<CellType> = (0..n as u64)
        .map(|c| match hash(seed ^ (c << 16)) % 20 {
            0..=4 => CellType::Air,
            5..=8 => CellType::Solid,
            _ => CellType::Fluid,
        })
        .collect();
    let [nx, ny, nz] = dims;
    let neighbours = |c: usize| {
        let (i, j, k) = (c % nx, (c / nx) % ny, c / (nx * ny));
        [
            (i + 1 < nx).then(|| c + 1),
            (i > 0).then(|| c - 1),
            (j + 1 < ny).then(|| c + nx),
            (j > 0).then(|| c - nx),
            (k + 1 < nz).then(|| c + nx * ny),
            (k > 0).then(|| c - nx * ny),
        ]
    };
    let mut seen = vec![false; n];
    for start in 0..n {
        if seen[start] || t[start] != CellType::Fluid {
            continue;
        }
        let mut stack = vec![start];
        seen[start] = true;
        let mut touches_air = false;
        while let Some(c) = stack.pop() {
            for m in neighbours(c).into_iter().flatten() {
                match t[m] {
                    CellType::Air => touches_air = true,
                    CellType::Fluid if !seen[m] => {
                        seen[m] = true;
                        stack.push(m);
                    }
                    _ => {}
                }
            }
        }
        if !touches_air {
            t[start] = CellType::Air;
        }
    }
    t
}

/// An n×(n+1)×n tank: n³ fluid with one layer of air on top (y up), walls solid.
fn tank_types(n: usize) -> ([usize; 3], Vec<CellType>) {
    let dims = [n, n + 1, n];
    let types = (0..count(dims))
        .map(|c| {
            if (c / n) % (n + 1) == n {
                CellType::Air
            } else {
                CellType::Fluid
            }
        })
        .collect();
    (dims, types)
}

/// A smooth right-hand side on the tank: its lowest mode, cos πx cos πz cos(πy/2) (the tank case
/// of docs/NUMERICS.md, "Validation cases", case 1 with y up), in Pa-like units.
///
/// Not a hydrostatic-like rhs with a large mean: there max|p|/‖b‖∞ grows like the depth², and the
/// residual of p rounded to f32 alone, about `2ε·max|p|/‖b‖∞`, exceeds 1e-5 relative at n = 16
/// (see `f32_floor`). This mode keeps max|p|/‖b‖∞ = 1/λ_min ≈ 12 at n = 16.
fn tank_rhs(dims: [usize; 3]) -> Vec<f32> {
    let n = dims[0] as f64;
    (0..count(dims))
        .map(|c| {
            let (i, j, k) = (
                c % dims[0],
                (c / dims[0]) % dims[1],
                c / (dims[0] * dims[1]),
            );
            let (x, y, z) = (
                (i as f64 + 0.5) / n,
                (j as f64 + 0.5) / n,
                (k as f64 + 0.5) / n,
            );
            let pi = std::f64::consts::PI;
            (1000.0 * (pi * x).cos() * (pi * z).cos() * (0.5 * pi * y).cos()) as f32
        })
        .collect()
}

/// The relative residual of the f64 solution `p` rounded to f32: the least an f32 solve can reach
/// (up to a small factor).
fn f32_floor(dims: [usize; 3], types: &[CellType], rhs: &[f32], p: &[f64]) -> f64 {
    let p: Vec<f32> = p.iter().map(|&v| v as f32).collect();
    cpu_residual(dims, types, rhs, &p, false)
}

/// A GPU problem: buffers of one grid, bound once.
struct Problem {
    dims: [usize; 3],
    field: FieldBuffers,
    scratch: ScratchBuffers,
    bindings: surge_gpu::passes::pressure::PressureBindings,
}

impl Problem {
    fn new(gpu: &(GpuContext, PressurePass), dims: [usize; 3], types: &[CellType]) -> Self {
        let (ctx, pass) = gpu;
        let grid = Grid::new(dims, 0.1);
        let sizes = Sizes::new(&grid, 1);
        let field = FieldBuffers::new(&ctx.device, &sizes);
        let scratch = ScratchBuffers::new(&ctx.device, &sizes);
        let n = count(dims) as u32;
        let params = GpuParams {
            dims: [dims[0] as u32, dims[1] as u32, dims[2] as u32, n],
            ..Default::default()
        };
        let params = params_uniform(&ctx.device, &ctx.queue, &params);
        let codes: Vec<u32> = types.iter().map(|&t| t as u32).collect();
        ctx.queue
            .write_buffer(&field.cell_type, 0, bytemuck::cast_slice(&codes));
        // Stale garbage in every work buffer: the solve must not need anything cleared first.
        let nan = vec![f32::NAN; count(dims)];
        for b in [
            &scratch.residual,
            &scratch.search,
            &scratch.product,
            &scratch.precond,
        ] {
            ctx.queue.write_buffer(b, 0, bytemuck::cast_slice(&nan));
        }
        let junk = vec![0xdead_beef_u32; (scratch.reduce_partials.size() / 4) as usize];
        ctx.queue
            .write_buffer(&scratch.reduce_partials, 0, bytemuck::cast_slice(&junk));
        let junk = vec![0x7fc0_0000_u32; (scratch.scalars.size() / 4) as usize];
        ctx.queue
            .write_buffer(&scratch.scalars, 0, bytemuck::cast_slice(&junk));
        let bindings = pass.bind(&ctx.device, &params, &field, &scratch);
        Self {
            dims,
            field,
            scratch,
            bindings,
        }
    }

    /// Solves from warm start `p0` and returns (p, report).
    fn solve(
        &self,
        gpu: &(GpuContext, PressurePass),
        method: PressureSolver,
        rhs: &[f32],
        p0: &[f32],
        max_iterations: u32,
    ) -> (Vec<f32>, PressureReport) {
        let (ctx, pass) = gpu;
        // The method is a setting of the shared pass: one solve at a time across the tests.
        static SOLVING: Mutex<()> = Mutex::new(());
        let _one = SOLVING.lock().unwrap_or_else(|e| e.into_inner());
        let n = count(self.dims);
        ctx.queue
            .write_buffer(&self.scratch.rhs, 0, bytemuck::cast_slice(rhs));
        ctx.queue
            .write_buffer(&self.field.pressure, 0, bytemuck::cast_slice(p0));
        pass.set_solver(&ctx.queue, method, TOLERANCE, default_omega(self.dims))
            .expect("a GPU pressure method");
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        pass.record(&mut encoder, &self.bindings, max_iterations, n as u32);
        ctx.queue.submit([encoder.finish()]);
        let p: Vec<f32> = read(&ctx.device, &ctx.queue, &self.field.pressure, n).expect("read p");
        let report = read_report(&ctx.device, &ctx.queue, &self.scratch).expect("read report");
        (p, report)
    }
}

/// CPU solve in f64 (method, tolerance, cap), from p = 0.
fn cpu_solve(
    dims: [usize; 3],
    types: &[CellType],
    rhs: &[f32],
    method: PressureSolver,
    tolerance: f64,
    max_iterations: u32,
) -> (Vec<f64>, surge_cpu::pressure::SolveReport) {
    let sys = PoissonSystem::from_cell_types(&Grid::new(dims, 0.1), types);
    let b: Vec<f64> = rhs.iter().map(|&v| f64::from(v)).collect();
    let mut p = vec![0.0; b.len()];
    let params = SolveParams {
        method,
        tolerance,
        max_iterations,
        sor_omega: Some(f64::from(default_omega(dims))),
    };
    let report = solve(&sys, &b, &mut p, &params, &mut SolverWorkspace::default());
    (p, report)
}

/// `‖b − A·p‖∞ / ‖b‖∞` over the unknowns, in f64, for the f32 `p`; with `mean` the mean of b over
/// the unknowns is removed first (singular systems).
fn cpu_residual(dims: [usize; 3], types: &[CellType], rhs: &[f32], p: &[f32], mean: bool) -> f64 {
    let sys = PoissonSystem::from_cell_types(&Grid::new(dims, 0.1), types);
    let unknown: Vec<usize> = (0..sys.len()).filter(|&c| sys.diag[c] != 0.0).collect();
    let mut b: Vec<f64> = rhs.iter().map(|&v| f64::from(v)).collect();
    if mean {
        let m = unknown.iter().map(|&c| b[c]).sum::<f64>() / unknown.len() as f64;
        for &c in &unknown {
            b[c] -= m;
        }
    }
    let p: Vec<f64> = p.iter().map(|&v| f64::from(v)).collect();
    let mut ap = vec![0.0; sys.len()];
    sys.apply(&p, &mut ap);
    let r = unknown
        .iter()
        .fold(0.0f64, |m, &c| m.max((b[c] - ap[c]).abs()));
    let bn = unknown.iter().fold(0.0f64, |m, &c| m.max(b[c].abs()));
    r / bn
}

/// Max |gpu − cpu| / max |cpu|.
fn relative_difference(gpu: &[f32], cpu: &[f64]) -> f64 {
    let scale = cpu.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let diff = gpu
        .iter()
        .zip(cpu)
        .fold(0.0f64, |m, (&g, &c)| m.max((f64::from(g) - c).abs()));
    diff / scale
}

fn methods() -> [PressureSolver; 4] {
    [
        PressureSolver::Jacobi,
        PressureSolver::Rbgs,
        PressureSolver::Pcg,
        PressureSolver::Mgpcg,
    ]
}

/// (a) Random cells 13×7×5, random rhs, random warm start (non-zero on air and solid cells too):
/// every method converges and matches the CPU solution; p is exactly 0 off the unknowns.
#[test]
fn random_cells_match_cpu() {
    let Some(gpu) = gpu() else { return };
    let dims = [13, 7, 5];
    let types = random_types(dims, 5);
    let n = count(dims);
    let rhs: Vec<f32> = (0..n as u64)
        .map(|c| 100.0 * signed_unit(c + 1000))
        .collect();
    let p0: Vec<f32> = (0..n as u64)
        .map(|c| 10.0 * signed_unit(c + 7000))
        .collect();
    let (reference, _) = cpu_solve(dims, &types, &rhs, PressureSolver::Pcg, 1e-10, 10_000);
    let sys = PoissonSystem::from_cell_types(&Grid::new(dims, 0.1), &types);
    let problem = Problem::new(gpu, dims, &types);
    for method in methods() {
        let (p, report) = problem.solve(gpu, method, &rhs, &p0, 400);
        let (_, cpu) = cpu_solve(dims, &types, &rhs, method, f64::from(TOLERANCE), 10_000);
        let diff = relative_difference(&p, &reference);
        let recomputed = cpu_residual(dims, &types, &rhs, &p, false);
        eprintln!(
            "{method:?} 13x7x5 random: GPU {report:?}, CPU iterations {}; |p − p_ref| / max|p| = \
             {diff:.2e}, residual recomputed in f64 {recomputed:.2e}",
            cpu.iterations
        );
        assert!(report.converged, "{method:?}: {report:?}");
        assert!(report.residual <= TOLERANCE, "{method:?}: {report:?}");
        assert!(report.iterations > 0, "{method:?}: {report:?}");
        assert!(diff <= 1e-4, "{method:?}: relative difference {diff:e}");
        assert!(
            recomputed <= 2e-5,
            "{method:?}: recomputed residual {recomputed:e}"
        );
        for (c, (&pc, &d)) in p.iter().zip(&sys.diag).enumerate() {
            if d == 0.0 {
                assert_eq!(
                    pc.to_bits(),
                    0,
                    "{method:?}: p[{c}] = {pc} off the unknowns"
                );
            }
        }
    }
}

/// (b) Tanks n³ of fluid under a layer of air (n = 8, 16), smooth rhs: GPU PCG and RBGS agree with
/// the CPU's PCG within 1e-4 relative to max|p|; iteration counts are printed (`--nocapture`).
///
/// Convergence to 1e-5 is required where f32 allows it comfortably (the residual of the rounded
/// exact solution, `f32_floor`, at most a fifth of the tolerance: n = 8). At n = 16 the floor is
/// 3.6e-6, a third of the tolerance: both converge on lavapipe (RBGS at 9.6e-6), but an adapter
/// with other rounding (WGSL division is not correctly rounded) may stall just above 1e-5; then the
/// solve must have stopped by the stall rule well before the cap, within 5× the floor.
#[test]
fn tanks_match_cpu_pcg() {
    let Some(gpu) = gpu() else { return };
    let cap = 1000;
    for n in [8, 16] {
        let (dims, types) = tank_types(n);
        let rhs = tank_rhs(dims);
        let zero = vec![0.0f32; count(dims)];
        let (reference, _) = cpu_solve(dims, &types, &rhs, PressureSolver::Pcg, 1e-10, 10_000);
        let floor = f32_floor(dims, &types, &rhs, &reference);
        let problem = Problem::new(gpu, dims, &types);
        for method in [PressureSolver::Rbgs, PressureSolver::Pcg] {
            let (p, report) = problem.solve(gpu, method, &rhs, &zero, cap);
            let (_, cpu) = cpu_solve(dims, &types, &rhs, method, f64::from(TOLERANCE), 10_000);
            let diff = relative_difference(&p, &reference);
            let recomputed = cpu_residual(dims, &types, &rhs, &p, false);
            eprintln!(
                "{method:?} tank {n}: GPU {report:?} (CPU {method:?} {} iterations); \
                 |p − p_cpu| / max|p| = {diff:.2e}, residual recomputed {recomputed:.2e} \
                 (f32 floor {floor:.2e})",
                cpu.iterations
            );
            assert!(
                diff <= 1e-4,
                "{method:?} tank {n}: relative difference {diff:e}"
            );
            assert!(
                recomputed <= 2e-5,
                "{method:?} tank {n}: residual {recomputed:e}"
            );
            if floor <= 0.2 * f64::from(TOLERANCE) {
                assert!(report.converged, "{method:?} tank {n}: {report:?}");
            } else if !report.converged {
                assert!(
                    f64::from(report.residual) <= 5.0 * floor && report.iterations < cap / 4,
                    "{method:?} tank {n}: {report:?} should have stalled near {floor:e}"
                );
            }
        }
    }
}

/// A grid of more than 65536 cells (43×41×38: 262 level-1 partials), so every reduction runs a
/// middle level of `reduce.wgsl` (PCG exercises both: sums for the dot products, maxima for the
/// residual checks): it still matches the CPU and repeats bit for bit.
#[test]
fn large_grid_uses_reduction_levels() {
    let Some(gpu) = gpu() else { return };
    let dims = [43, 41, 38];
    let types = random_types(dims, 21);
    let n = count(dims);
    let rhs: Vec<f32> = (0..n as u64)
        .map(|c| 100.0 * signed_unit(c + 4242))
        .collect();
    let zero = vec![0.0f32; n];
    let (reference, _) = cpu_solve(dims, &types, &rhs, PressureSolver::Pcg, 1e-10, 10_000);
    let problem = Problem::new(gpu, dims, &types);
    let (p, report) = problem.solve(gpu, PressureSolver::Pcg, &rhs, &zero, 64);
    let diff = relative_difference(&p, &reference);
    let recomputed = cpu_residual(dims, &types, &rhs, &p, false);
    eprintln!("Pcg 43x41x38: GPU {report:?}, difference {diff:.2e}, residual {recomputed:.2e}");
    assert!(report.converged, "{report:?}");
    assert!(diff <= 1e-4, "relative difference {diff:e}");
    assert!(recomputed <= 2e-5, "recomputed residual {recomputed:e}");
    let (again, report_again) = problem.solve(gpu, PressureSolver::Pcg, &rhs, &zero, 64);
    assert_eq!(report, report_again);
    assert!(
        p.iter()
            .zip(&again)
            .all(|(a, b)| a.to_bits() == b.to_bits()),
        "repeat differs"
    );
}

/// A hydrostatic column 8×33×8 (32 cells of fluid under air, b = ρgΔx in the bottom row as the
/// divergence pass gives for liquid at rest): max|p| = 32·‖b‖∞, f32 floor 2.5e-6. PCG must still
/// reach 1e-5, which plain f32 updates could not (they stall at 2.7e-5 here); the double-float
/// iterate gets there, and matches the CPU within 1e-4 relative to max|p|.
#[test]
fn hydrostatic_column_converges_in_f32() {
    let Some(gpu) = gpu() else { return };
    let depth = 32;
    let dims = [8, depth + 1, 8];
    let row = |c: usize| (c / dims[0]) % dims[1];
    let types: Vec<CellType> = (0..count(dims))
        .map(|c| {
            if row(c) == depth {
                CellType::Air
            } else {
                CellType::Fluid
            }
        })
        .collect();
    let rhs: Vec<f32> = (0..count(dims))
        .map(|c| {
            if row(c) == 0 {
                1000.0 * 9.81 * 0.01
            } else {
                0.0
            }
        })
        .collect();
    let (reference, cpu) = cpu_solve(dims, &types, &rhs, PressureSolver::Pcg, 1e-10, 10_000);
    let floor = f32_floor(dims, &types, &rhs, &reference);
    let problem = Problem::new(gpu, dims, &types);
    for method in [PressureSolver::Pcg, PressureSolver::Mgpcg] {
        let (p, report) = problem.solve(gpu, method, &rhs, &vec![0.0; count(dims)], 300);
        let diff = relative_difference(&p, &reference);
        let recomputed = cpu_residual(dims, &types, &rhs, &p, false);
        eprintln!(
            "hydrostatic column {depth}: GPU {method:?} {report:?} (CPU MIC(0)-PCG {} iterations \
             to 1e-10), difference {diff:.2e}, residual {recomputed:.2e}, f32 floor {floor:.2e}",
            cpu.iterations
        );
        assert!(report.converged, "{method:?}: {report:?}");
        assert!(diff <= 1e-4, "{method:?}: relative difference {diff:e}");
        assert!(
            recomputed <= 2e-5,
            "{method:?}: recomputed residual {recomputed:e}"
        );
    }
}

/// Largest difference `|p_gpu − p_cpu| / max|p_cpu|` between GPU MGPCG and CPU MGPCG, both solved to
/// 1e-5 from zero: each is within the tolerance of the exact solution (f64 on the CPU, f32 with a
/// double-float iterate on the GPU), so they differ by about the solution error of either, as the
/// other methods against the 1e-10 reference.
const MGPCG_MATCH: f64 = 1e-4;

/// GPU MGPCG on random fluid/air/solid cells of awkward sizes (odd axes on every level: 13×7×5 →
/// 7×4×3; 27×15×9 → 14×8×5 → 7×4×3; 37×21×19 → 19×11×10 → 10×6×5 → 5×3×3; and 6×5×7, 210 cells,
/// its own coarsest level, solved by the sweeps alone) matches the CPU's MGPCG within [`MGPCG_MATCH`], converges, and takes about the CPU's
/// iterations (rounded up to the next check, plus at most one check).
#[test]
fn mgpcg_matches_cpu_mgpcg_on_random_cells() {
    let Some(gpu) = gpu() else { return };
    for (dims, seed) in [
        ([13, 7, 5], 5),
        ([27, 15, 9], 8),
        ([37, 21, 19], 13),
        ([6, 5, 7], 17),
    ] {
        let types = random_types(dims, seed);
        let n = count(dims);
        let rhs: Vec<f32> = (0..n as u64)
            .map(|c| 100.0 * signed_unit(c + 1000 * seed))
            .collect();
        let zero = vec![0.0f32; n];
        let (cpu_p, cpu) = cpu_solve(
            dims,
            &types,
            &rhs,
            PressureSolver::Mgpcg,
            f64::from(TOLERANCE),
            1000,
        );
        let problem = Problem::new(gpu, dims, &types);
        let (p, report) = problem.solve(gpu, PressureSolver::Mgpcg, &rhs, &zero, 64);
        let diff = relative_difference(&p, &cpu_p);
        let recomputed = cpu_residual(dims, &types, &rhs, &p, false);
        eprintln!(
            "Mgpcg {dims:?} random: GPU {report:?}, CPU {} iterations; |p_gpu − p_cpu| / max|p| = \
             {diff:.2e}, residual recomputed {recomputed:.2e}",
            cpu.iterations
        );
        assert!(cpu.converged && report.converged, "{dims:?}: {report:?}");
        assert!(
            diff <= MGPCG_MATCH,
            "{dims:?}: relative difference {diff:e}"
        );
        assert!(recomputed <= 2e-5, "{dims:?}: residual {recomputed:e}");
        let cpu_checks = cpu.iterations.next_multiple_of(CHECK_INTERVAL);
        assert!(
            report.iterations <= cpu_checks + CHECK_INTERVAL,
            "{dims:?}: GPU {} iterations, CPU {}",
            report.iterations,
            cpu.iterations
        );
    }
}

/// A tank of `dims`: fluid with the top y layer air, walls solid.
fn tank_of(dims: [usize; 3]) -> Vec<CellType> {
    (0..count(dims))
        .map(|c| {
            if (c / dims[0]) % dims[1] == dims[1] - 1 {
                CellType::Air
            } else {
                CellType::Fluid
            }
        })
        .collect()
}

/// Most MGPCG iterations to 1e-5 on the tanks of [`mgpcg_iteration_counts`].
const MGPCG_MAX_ITERATIONS: u32 = 30;

/// Iteration counts of GPU MGPCG to 1e-5 on a 32³ and a 64×32×32 tank of fluid (plus one layer of
/// air on top) with a random right-hand side: at most [`MGPCG_MAX_ITERATIONS`], and at most one
/// check more than the CPU's MGPCG (its count rounded up to the next check). The GPU reports
/// counts in whole checks, so the iterations it needs are also found by capping: the least cap
/// whose final residual meets 1e-5 must be at most one more than the CPU's count (lavapipe: 6 and
/// 6, as the CPU; with 4 coarsest sweeps instead of 16 it took 7 and 8). GPU PCG's count and the
/// wall time of each solve with its readback are printed (`--nocapture`) for comparison.
#[test]
fn mgpcg_iteration_counts() {
    let Some(gpu) = gpu() else { return };
    for dims in [[32, 33, 32], [64, 33, 32]] {
        let types = tank_of(dims);
        let n = count(dims);
        let rhs: Vec<f32> = (0..n as u64)
            .map(|c| 1000.0 * signed_unit(c + 99))
            .collect();
        let zero = vec![0.0f32; n];
        let problem = Problem::new(gpu, dims, &types);
        let (_, cpu) = cpu_solve(
            dims,
            &types,
            &rhs,
            PressureSolver::Mgpcg,
            f64::from(TOLERANCE),
            1000,
        );
        let (_, cpu_pcg) = cpu_solve(
            dims,
            &types,
            &rhs,
            PressureSolver::Pcg,
            f64::from(TOLERANCE),
            1000,
        );
        let mut mg = PressureReport::default();
        for (method, cap) in [(PressureSolver::Pcg, 400), (PressureSolver::Mgpcg, 48)] {
            // Once for the count (and to warm the pipelines up), once timed with the cap at that
            // count, so that no idle iterations are recorded.
            let (_, first) = problem.solve(gpu, method, &rhs, &zero, cap);
            let start = std::time::Instant::now();
            let (p, report) = problem.solve(gpu, method, &rhs, &zero, first.iterations.max(1));
            let ms = start.elapsed().as_secs_f64() * 1e3;
            let recomputed = cpu_residual(dims, &types, &rhs, &p, false);
            eprintln!(
                "{dims:?} tank, random b: GPU {method:?} {report:?} in {ms:.1} ms (cap = its count, \
                 with readback); residual recomputed {recomputed:.2e}; CPU Mgpcg {} iterations, CPU \
                 MIC(0)-Pcg {}",
                cpu.iterations, cpu_pcg.iterations
            );
            assert!(report.converged, "{dims:?} {method:?}: {report:?}");
            if method == PressureSolver::Mgpcg {
                mg = report;
            }
        }
        assert!(cpu.converged, "{dims:?}: CPU {cpu:?}");
        assert!(
            mg.iterations <= MGPCG_MAX_ITERATIONS,
            "{dims:?}: {} GPU MGPCG iterations",
            mg.iterations
        );
        let cpu_checks = cpu.iterations.next_multiple_of(CHECK_INTERVAL);
        assert!(
            mg.iterations <= cpu_checks + CHECK_INTERVAL,
            "{dims:?}: GPU {} iterations, CPU {}",
            mg.iterations,
            cpu.iterations
        );
        let needed = (1..=MGPCG_MAX_ITERATIONS)
            .find(|&cap| {
                problem
                    .solve(gpu, PressureSolver::Mgpcg, &rhs, &zero, cap)
                    .1
                    .converged
            })
            .unwrap_or(u32::MAX);
        eprintln!(
            "{dims:?} tank: GPU MGPCG needs {needed} iterations, CPU MGPCG {}",
            cpu.iterations
        );
        assert!(
            needed <= cpu.iterations + 1,
            "{dims:?}: GPU needs {needed} iterations, CPU {}",
            cpu.iterations
        );
    }
}

/// (c) The same solve twice gives bit-identical p and reports.
#[test]
fn solves_are_bit_identical() {
    let Some(gpu) = gpu() else { return };
    let dims = [13, 7, 5];
    let types = random_types(dims, 9);
    let n = count(dims);
    let rhs: Vec<f32> = (0..n as u64).map(|c| signed_unit(c + 31)).collect();
    let zero = vec![0.0f32; n];
    let problem = Problem::new(gpu, dims, &types);
    for method in methods() {
        let first = problem.solve(gpu, method, &rhs, &zero, 500);
        let second = problem.solve(gpu, method, &rhs, &zero, 500);
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&first.0), bits(&second.0), "{method:?}: p differs");
        assert_eq!(first.1, second.1, "{method:?}: report differs");
    }
}

/// (d) A cap of 3 iterations (1 for MGPCG): not converged, that many iterations, and the reported residual is that of the
/// returned p. Jacobi and RBGS take the CPU's steps exactly, so p matches the CPU after 3 sweeps
/// (1e-5 relative: same operations in f32 vs f64).
#[test]
fn iteration_cap_is_reported() {
    let Some(gpu) = gpu() else { return };
    let dims = [13, 7, 5];
    let types = random_types(dims, 5);
    let n = count(dims);
    let rhs: Vec<f32> = (0..n as u64)
        .map(|c| 100.0 * signed_unit(c + 1000))
        .collect();
    let zero = vec![0.0f32; n];
    let problem = Problem::new(gpu, dims, &types);
    for method in methods() {
        // MGPCG is capped at 1: after 3 iterations its residual (4.5e-4) is so small that the f32
        // evaluation of the report differs from the f64 one by 1e-5 of it.
        let cap = if method == PressureSolver::Mgpcg {
            1
        } else {
            3
        };
        let (p, report) = problem.solve(gpu, method, &rhs, &zero, cap);
        assert!(!report.converged, "{method:?}: {report:?}");
        assert_eq!(report.iterations, cap, "{method:?}: {report:?}");
        let recomputed = cpu_residual(dims, &types, &rhs, &p, false);
        assert!(
            (f64::from(report.residual) - recomputed).abs() <= 1e-5 * recomputed.max(1e-3),
            "{method:?}: reported {} vs recomputed {recomputed}",
            report.residual
        );
        if matches!(method, PressureSolver::Jacobi | PressureSolver::Rbgs) {
            let (cpu, cpu_report) = cpu_solve(dims, &types, &rhs, method, 1e-30, 3);
            assert_eq!(cpu_report.iterations, 3);
            let diff = relative_difference(&p, &cpu);
            assert!(diff <= 1e-5, "{method:?}: 3 sweeps differ by {diff:e}");
        }
    }
}

/// A closed box entirely of fluid (no air: singular): PCG and MGPCG project out the mean of b, as
/// the CPU does, and return the zero-mean solution.
#[test]
fn singular_closed_box_matches_cpu() {
    let Some(gpu) = gpu() else { return };
    let dims = [13, 7, 5];
    let n = count(dims);
    let types = vec![CellType::Fluid; n];
    let rhs: Vec<f32> = (0..n as u64)
        .map(|c| 50.0 + 100.0 * signed_unit(c + 77))
        .collect();
    let p0: Vec<f32> = (0..n as u64).map(|c| signed_unit(c + 99)).collect();
    let (reference, cpu) = cpu_solve(dims, &types, &rhs, PressureSolver::Pcg, 1e-10, 10_000);
    let problem = Problem::new(gpu, dims, &types);
    for method in [PressureSolver::Pcg, PressureSolver::Mgpcg] {
        let (p, report) = problem.solve(gpu, method, &rhs, &p0, 1000);
        let diff = relative_difference(&p, &reference);
        let recomputed = cpu_residual(dims, &types, &rhs, &p, true);
        let mean = p.iter().map(|&x| f64::from(x)).sum::<f64>() / n as f64;
        let scale = reference.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        eprintln!(
            "singular box: GPU {method:?} {report:?} (CPU {} iterations), difference \
             {diff:.2e}, residual {recomputed:.2e}, mean/max {:.2e}",
            cpu.iterations,
            mean / scale
        );
        assert!(report.converged, "{method:?}: {report:?}");
        assert!(diff <= 1e-4, "{method:?}: relative difference {diff:e}");
        assert!(
            recomputed <= 2e-5,
            "{method:?}: recomputed residual {recomputed:e}"
        );
        assert!(mean.abs() <= 1e-6 * scale, "{method:?}: mean {mean}");
    }
}

/// b = 0: p = 0 after 0 iterations, converged, whatever the warm start.
#[test]
fn zero_rhs_gives_zero_pressure() {
    let Some(gpu) = gpu() else { return };
    let dims = [13, 7, 5];
    let types = random_types(dims, 3);
    let n = count(dims);
    let p0: Vec<f32> = (0..n as u64).map(|c| signed_unit(c + 5)).collect();
    let problem = Problem::new(gpu, dims, &types);
    for method in methods() {
        let (p, report) = problem.solve(gpu, method, &vec![0.0; n], &p0, 50);
        assert!(p.iter().all(|&x| x == 0.0), "{method:?}");
        assert_eq!(
            report,
            PressureReport {
                iterations: 0,
                residual: 0.0,
                converged: true,
                at_floor: false,
            },
            "{method:?}"
        );
    }
}

/// Checks are spaced as documented, and a warm start that already solves the system stops after 0
/// iterations.
#[test]
fn converged_warm_start_takes_no_iterations() {
    let Some(gpu) = gpu() else { return };
    let dims = [13, 7, 5];
    let types = random_types(dims, 11);
    let n = count(dims);
    let rhs: Vec<f32> = (0..n as u64).map(|c| signed_unit(c + 3)).collect();
    let zero = vec![0.0f32; n];
    let problem = Problem::new(gpu, dims, &types);
    for method in methods() {
        let (p, first) = problem.solve(gpu, method, &rhs, &zero, 400);
        assert!(first.converged, "{method:?}: {first:?}");
        assert!(
            first.iterations % CHECK_INTERVAL == 0,
            "{method:?}: {first:?} (checks every {CHECK_INTERVAL})"
        );
        let (_, again) = problem.solve(gpu, method, &rhs, &p, 400);
        assert_eq!(again.iterations, 0, "{method:?}: {again:?}");
        assert!(again.converged, "{method:?}: {again:?}");
    }
}

/// `SolverUniform` matches naga's layout of `struct Solver` in every shader that declares it.
#[test]
fn solver_uniform_matches_wgsl_layout() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shaders");
    let mut checked = 0;
    for file in [
        "pressure_control.wgsl",
        "pressure_jacobi.wgsl",
        "pressure_rbgs.wgsl",
        "pressure_pcg.wgsl",
    ] {
        let body = std::fs::read_to_string(dir.join(file)).expect("shader source");
        let source = surge_gpu::shader::pass_source(file, &body);
        let module = naga::front::wgsl::parse_str(&source)
            .unwrap_or_else(|e| panic!("{file}: {}", e.emit_to_string(&source)));
        let (handle, ty) = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some("Solver"))
            .unwrap_or_else(|| panic!("struct Solver in {file}"));
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(module.to_ctx()).expect("layout");
        let naga::TypeInner::Struct { members, span } = &ty.inner else {
            panic!("Solver is not a struct")
        };
        let size = std::mem::size_of::<SolverUniform>();
        assert_eq!(*span as usize, size, "{file}: size");
        assert_eq!(layouter[handle].size as usize, size, "{file}: size");
        let rust = [
            ("tolerance", std::mem::offset_of!(SolverUniform, tolerance)),
            ("omega", std::mem::offset_of!(SolverUniform, omega)),
            ("method", std::mem::offset_of!(SolverUniform, method)),
            ("zero", std::mem::offset_of!(SolverUniform, zero)),
        ];
        assert_eq!(members.len(), rust.len(), "{file}: member count");
        for (m, (name, offset)) in members.iter().zip(&rust) {
            assert_eq!(m.name.as_deref(), Some(*name), "{file}");
            assert_eq!(m.offset as usize, *offset, "{file}: offset of {name}");
        }
        checked += 1;
    }
    assert_eq!(checked, 4);
}

/// Every pressure shader parses and validates with the prelude (the workspace-wide check in
/// `shaders.rs` covers them too; this one names the file first when iterating on them).
#[test]
fn pressure_shaders_validate() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shaders");
    for file in [
        "reduce.wgsl",
        "pressure_control.wgsl",
        "pressure_jacobi.wgsl",
        "pressure_rbgs.wgsl",
        "pressure_pcg.wgsl",
        "pressure_mg.wgsl",
    ] {
        let body = std::fs::read_to_string(dir.join(file)).expect("shader source");
        let source = surge_gpu::shader::pass_source(file, &body);
        let module = naga::front::wgsl::parse_str(&source)
            .unwrap_or_else(|e| panic!("{file}: {}", e.emit_to_string(&source)));
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        )
        .validate(&module)
        .unwrap_or_else(|e| panic!("{file}: {}", e.emit_to_string(&source)));
    }
}
