//! GPU pressure solves on nearly-still liquid: the sloshing tank of docs/NUMERICS.md, "Validation
//! cases", case 3 just after its release and a tank at hydrostatic rest, where max|p| ≫ ‖b‖∞ and
//! the f32 floor of the relative residual is largest. The cell-centre condition's system
//! throughout (`cell_centre_without_volume_correction`).
//!
//! Run: `cargo test --release -p surge-gpu --test gpu_still -- --nocapture` (on lavapipe when no
//! GPU is present); the report behind the numbers in `passes/pressure.rs` is
//! `-- --ignored --nocapture still_liquid_report`.

use std::time::Instant;

use glam::Vec3;
use surge_core::reference::{Sloshing, tank};
use surge_core::{CellType, PressureSolver, Scene};
use surge_cpu::CpuSimulation;
use surge_cpu::pressure::{PoissonSystem, SolveParams, SolverWorkspace, solve};
use surge_gpu::GpuSimulation;
use surge_gpu::passes::pressure::{CHECK_INTERVAL, read_report};
use surge_gpu::testing::{read, test_context};

/// The cases: (name, scene, initial particles or `None` for the scene's own boxes).
fn cases() -> Vec<(&'static str, Scene, Option<Vec<Vec3>>)> {
    let s = Sloshing::new(96, 0.005);
    // A still tank: 24×24×6 cells, 12 deep (gpu_physics' hydrostatic case).
    let still = tank([0.12, 0.12, 0.03], 0.005, [0.12, 0.06, 0.03]);
    vec![
        ("sloshing 96", s.scene, Some(s.positions)),
        ("still tank 24x24x6", still, None),
    ]
}

/// The scene as these tests solve it: without the volume correction, whose second solve of the
/// pressure system would leave its own right-hand side in the scratch buffers these tests read,
/// and with the cell-centre surface, the system [`gpu_system`] rebuilds from the cell types alone
/// (the ghost fluid's 1/θ diagonal lives in the GPU's face weights, which it does not read).
fn cell_centre_without_volume_correction(scene: &Scene) -> Scene {
    let mut scene = scene.clone();
    scene.physics.volume_correction = 0.0;
    scene.solver.free_surface = surge_core::FreeSurface::CellCentre;
    scene
}

fn gpu_sim(ctx: &surge_gpu::GpuContext, scene: &Scene, p: &Option<Vec<Vec3>>) -> GpuSimulation {
    let scene = &cell_centre_without_volume_correction(scene);
    match p {
        Some(p) => {
            let v = vec![Vec3::ZERO; p.len()];
            GpuSimulation::from_particles(&ctx.device, &ctx.queue, scene, p, &v)
        }
        None => GpuSimulation::new(&ctx.device, &ctx.queue, scene),
    }
    .expect("valid scene")
}

fn cpu_sim(scene: &Scene, p: &Option<Vec<Vec3>>) -> CpuSimulation {
    let scene = &cell_centre_without_volume_correction(scene);
    match p {
        Some(p) => CpuSimulation::from_particles(scene, p.clone(), vec![Vec3::ZERO; p.len()]),
        None => CpuSimulation::new(scene),
    }
    .expect("valid scene")
}

/// `‖b − A·p‖∞ / ‖b‖∞` in f64 over the unknowns.
fn residual(sys: &PoissonSystem, b: &[f64], p: &[f64]) -> f64 {
    let mut ap = vec![0.0; sys.len()];
    sys.apply(p, &mut ap);
    let (mut r, mut bn) = (0.0f64, 0.0f64);
    for c in 0..sys.len() {
        if sys.diag[c] != 0.0 {
            r = r.max((b[c] - ap[c]).abs());
            bn = bn.max(b[c].abs());
        }
    }
    r / bn
}

/// CG preconditioned by the diagonal (the GPU's PCG) in f64 from `x0`, stopping on
/// `‖b − A·x‖∞ ≤ tolerance·‖b‖∞` checked every iteration: its iteration count.
fn jacobi_pcg(sys: &PoissonSystem, b: &[f64], x0: &[f64], tolerance: f64) -> u32 {
    jacobi_pcg_x(sys, b, x0, tolerance).0
}

/// [`jacobi_pcg`] with its solution.
fn jacobi_pcg_x(sys: &PoissonSystem, b: &[f64], x0: &[f64], tolerance: f64) -> (u32, Vec<f64>) {
    let n = sys.len();
    let unknown: Vec<bool> = sys.diag.iter().map(|&d| d != 0.0).collect();
    let mut x: Vec<f64> = (0..n)
        .map(|c| if unknown[c] { x0[c] } else { 0.0 })
        .collect();
    let mut ap = vec![0.0; n];
    sys.apply(&x, &mut ap);
    let mut r: Vec<f64> = (0..n)
        .map(|c| if unknown[c] { b[c] - ap[c] } else { 0.0 })
        .collect();
    let norm = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let bn = (0..n)
        .filter(|&c| unknown[c])
        .fold(0.0f64, |m, c| m.max(b[c].abs()));
    let precond = |r: &[f64]| -> Vec<f64> {
        (0..n)
            .map(|c| {
                if unknown[c] {
                    r[c] / f64::from(sys.diag[c])
                } else {
                    0.0
                }
            })
            .collect()
    };
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let mut z = precond(&r);
    let mut s = z.clone();
    let mut rho = dot(&z, &r);
    for it in 0..100_000 {
        if norm(&r) <= tolerance * bn {
            return (it, x);
        }
        sys.apply(&s, &mut ap);
        let alpha = rho / dot(&s, &ap);
        for c in 0..n {
            x[c] += alpha * s[c];
            r[c] -= alpha * ap[c];
        }
        z = precond(&r);
        let rho_new = dot(&z, &r);
        for c in 0..n {
            s[c] = z[c] + rho_new / rho * s[c];
        }
        rho = rho_new;
    }
    (u32::MAX, x)
}

/// Report, run by hand: per substep of the first 12 frames, the GPU's iterations, residual and
/// converged flag, the checks since the last new best residual, ‖b‖∞, max|p|, the f32 floor two
/// ways (`ulp(max|p|)/‖b‖∞`, and the residual of the exact f64 solution rounded to f32), and the
/// CPU's iterations on the very same system from the same warm start.
#[test]
#[ignore = "report, run by hand"]
fn still_liquid_report() {
    let Some(ctx) = test_context() else { return };
    for (name, mut scene, particles) in cases() {
        for solver in [PressureSolver::Mgpcg, PressureSolver::Pcg] {
            scene.solver.pressure = solver;
            let start = Instant::now();
            let mut sim = gpu_sim(&ctx, &scene, &particles);
            let mut cpu = cpu_sim(&scene, &particles);
            let grid = sim.grid();
            let n = grid.cell_count();
            let (mut total, mut cpu_sim_total, mut cpu_same_total) = (0, 0, 0);
            let mut diag_total = 0u64;
            let mut warm: Vec<f32> = vec![0.0; n];
            let mut gpu_seconds = 0.0;
            for frame in 1..=12 {
                let t = Instant::now();
                let stats = sim.frame(&ctx.device, &ctx.queue, None).expect("stable");
                gpu_seconds += t.elapsed().as_secs_f64();
                let cs = cpu.advance_frame().expect("stable");
                let words: Vec<u32> =
                    read(&ctx.device, &ctx.queue, &sim.scratch().scalars, 17).expect("read");
                let (sys, b, p) = gpu_system(&ctx, &sim);
                let solve_cpu = |p0: &[f64], method, tol| {
                    let mut x = p0.to_vec();
                    let params = SolveParams {
                        method,
                        tolerance: tol,
                        max_iterations: 10_000,
                        sor_omega: None,
                    };
                    let r = solve(&sys, &b, &mut x, &params, &mut SolverWorkspace::default());
                    (x, r)
                };
                let (exact, _) = solve_cpu(&vec![0.0; n], PressureSolver::Pcg, 1e-13);
                let rounded: Vec<f64> = exact.iter().map(|&v| f64::from(v as f32)).collect();
                let floor = residual(&sys, &b, &rounded);
                let w: Vec<f64> = warm.iter().map(|&v| f64::from(v)).collect();
                let (_, same) = solve_cpu(&w, solver, 1e-5);
                let diag_pcg = jacobi_pcg(&sys, &b, &w, 1e-5);
                let maxp = p.iter().fold(0.0f32, |m, v| m.max(v.abs()));
                let bnorm = f32::from_bits(words[5]);
                let ulp = f32::from_bits(maxp.to_bits() + 1) - maxp;
                let recomputed = residual(
                    &sys,
                    &b,
                    &p.iter().map(|&v| f64::from(v)).collect::<Vec<_>>(),
                );
                eprintln!(
                    "{name} {solver:?} frame {frame}: {} substep(s), {} its, residual {:.3e} \
                     (recomputed {recomputed:.3e}), converged {}, best {:.3e}, stale {}, \
                     |b| {bnorm:.3e}, max|p| {maxp:.1}, ulp/|b| {:.2e}, f32 floor {floor:.2e}; \
                     CPU same system+warm start {} its (f64 diagonal PCG {diag_pcg}); CPU sim {} its",
                    stats.substeps,
                    stats.pressure_iterations,
                    stats.pressure_residual,
                    words[2],
                    f32::from_bits(words[14]),
                    words[15],
                    ulp / bnorm,
                    same.iterations,
                    cs.pressure_iterations,
                );
                total += stats.pressure_iterations;
                cpu_sim_total += cs.pressure_iterations;
                cpu_same_total += u64::from(same.iterations);
                diag_total += u64::from(diag_pcg);
                warm = p;
            }
            eprintln!(
                "== {name} {solver:?}: GPU {total} iterations in 12 frames, CPU on the same \
                 systems {cpu_same_total} (f64 diagonal PCG {diag_total}), CPU sim {cpu_sim_total}; \
                 GPU frames {gpu_seconds:.2} s, all {:.1} s",
                start.elapsed().as_secs_f64()
            );
        }
    }
}

/// The GPU's system of the last substep (types → CPU system, rhs in f64) and its solution p.
fn gpu_system(
    ctx: &surge_gpu::GpuContext,
    sim: &GpuSimulation,
) -> (PoissonSystem, Vec<f64>, Vec<f32>) {
    let n = sim.grid().cell_count();
    let rhs: Vec<f32> = read(&ctx.device, &ctx.queue, &sim.scratch().rhs, n).expect("read");
    let p: Vec<f32> = read(&ctx.device, &ctx.queue, &sim.field().pressure, n).expect("read");
    let codes: Vec<u32> = read(&ctx.device, &ctx.queue, &sim.field().cell_type, n).expect("read");
    let types: Vec<CellType> = codes
        .iter()
        .map(|&t| match t {
            0 => CellType::Air,
            1 => CellType::Fluid,
            _ => CellType::Solid,
        })
        .collect();
    let sys = PoissonSystem::from_cell_types(&sim.grid(), &types);
    (sys, rhs.iter().map(|&v| f64::from(v)).collect(), p)
}

/// The sloshing tank of docs/NUMERICS.md, "Validation cases", case 3 (96×72×2 cells, 48 deep,
/// released from rest), the case where GPU solves used to crawl: its f32 floor (the relative
/// residual of the exact solution rounded to f32) is 0.9–1.4e-5, mostly above the tolerance of
/// 1e-5, so before the floor rule nearly every solve ran into the stall detector (MGPCG ≈ 136
/// iterations a substep against the CPU's 4–7) and reported not converged. Now, per substep (one a
/// frame):
/// - every GPU solve reports converged, at least one of them at its f32 floor;
/// - MGPCG (12 frames) in at most 3× the CPU twin's MGPCG iterations, PCG (diagonal
///   preconditioner, 4 frames) in at most 1.5× those of the same method in f64 on the same
///   system from the same warm start, each rounded up to the check interval;
/// - no real error is left: `|p − p*|` (p* solved in f64 to 1e-13) is at most 1.1× what the same
///   method in f64 leaves when stopped by the tolerance rule itself, plus 1 ulp of max|p*| (MGPCG:
///   0.5 ulp, the exact solution rounded; PCG: 33–75 ulp, where f64 diagonal PCG at 1e-5 leaves
///   33–189).
#[test]
fn nearly_still_tank_converges_at_the_f32_floor() {
    let Some(ctx) = test_context() else { return };
    let start = Instant::now();
    let case = Sloshing::new(96, 0.005);
    let particles = Some(case.positions);
    let k = u64::from(CHECK_INTERVAL);
    for (solver, frames, factor) in [
        (PressureSolver::Mgpcg, 12, 3.0),
        (PressureSolver::Pcg, 4, 1.5),
    ] {
        let mut scene = case.scene.clone();
        scene.solver.pressure = solver;
        let mut sim = gpu_sim(&ctx, &scene, &particles);
        let mut cpu = cpu_sim(&scene, &particles);
        let n = sim.grid().cell_count();
        let mut warm = vec![0.0f64; n];
        let (mut floors, mut worst) = (0, 0.0f64);
        for frame in 1..=frames {
            let stats = sim.frame(&ctx.device, &ctx.queue, None).expect("stable");
            let cs = cpu.advance_frame().expect("stable");
            assert_eq!((stats.substeps, cs.substeps), (1, 1), "frame {frame}");
            let report = read_report(&ctx.device, &ctx.queue, sim.scratch()).expect("report");
            let (sys, b, p) = gpu_system(&ctx, &sim);
            // The twin: the same method in f64 on this system from this warm start, to 1e-5.
            let (twin_iterations, twin) = if solver == PressureSolver::Mgpcg {
                let (x, r) = cpu_solve(&sys, &b, &warm, solver, 1e-5);
                (u64::from(r.iterations), x)
            } else {
                let (i, x) = jacobi_pcg_x(&sys, &b, &warm, 1e-5);
                (u64::from(i), x)
            };
            let bound = ((factor * twin_iterations as f64).ceil() as u64)
                .next_multiple_of(k)
                .max(k);
            let (exact, r) = cpu_solve(&sys, &b, &vec![0.0; n], PressureSolver::Pcg, 1e-13);
            assert!(r.converged, "{r:?}");
            let maxp = exact.iter().fold(0.0f64, |m, v| m.max(v.abs())) as f32;
            let ulp = f64::from(f32::from_bits(maxp.to_bits() + 1) - maxp);
            let p: Vec<f64> = p.iter().map(|&v| f64::from(v)).collect();
            let ulps = |x: &[f64]| {
                x.iter()
                    .zip(&exact)
                    .fold(0.0f64, |m, (a, e)| m.max((a - e).abs()))
                    / ulp
            };
            let (error, twin_error) = (ulps(&p), ulps(&twin));
            eprintln!(
                "{solver:?} frame {frame}: GPU {report:?}, bound {bound} (f64 twin \
                 {twin_iterations}); |p − p*| = {error:.2} ulp of max|p*| (f64 twin {twin_error:.2})"
            );
            assert!(report.converged, "{solver:?} frame {frame}: {report:?}");
            assert!(
                u64::from(report.iterations) <= bound,
                "{solver:?} frame {frame}: {report:?}, bound {bound}"
            );
            assert!(
                error <= 1.1 * twin_error + 1.0,
                "{solver:?} frame {frame}: |p − p*| = {error} ulp, f64 twin {twin_error}"
            );
            floors += u32::from(report.at_floor);
            worst = worst.max(error);
            warm = p;
        }
        eprintln!(
            "{solver:?}: {floors} of {frames} solves converged at the f32 floor, worst |p − p*| \
             {worst:.2} ulp; {:.1} s",
            start.elapsed().as_secs_f64()
        );
        assert!(
            floors > 0,
            "{solver:?}: the case no longer reaches the floor"
        );
    }
}

/// A CPU solve in f64 of `sys` from `x0` (method, tolerance), with its report.
fn cpu_solve(
    sys: &PoissonSystem,
    b: &[f64],
    x0: &[f64],
    method: PressureSolver,
    tolerance: f64,
) -> (Vec<f64>, surge_cpu::pressure::SolveReport) {
    let mut x = x0.to_vec();
    let params = SolveParams {
        method,
        tolerance,
        max_iterations: 10_000,
        sor_omega: None,
    };
    let r = solve(sys, b, &mut x, &params, &mut SolverWorkspace::default());
    (x, r)
}
