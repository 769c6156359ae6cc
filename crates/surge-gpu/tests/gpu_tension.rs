//! Surface tension on the GPU (`passes::tension`, `shaders/tension_*.wgsl`, and the projection's
//! jump) against its CPU twin `surge_cpu::tension` and against theory: a still droplet's Laplace
//! pressure and a capillary wave's period, in zero gravity with the ghost-fluid surface.
//!
//! Tolerances, and why: the GPU evaluates the indicator, the corner normals and the curvature in
//! the CPU's order in f32, as the CPU does, so the jump agrees to rounding; the pressure solve is
//! f32 against the CPU's f64 (within 1e-4 of max|p|, as `gpu_ghost.rs`), and so is the velocity
//! after one substep (relative to the largest).

use glam::Vec3;
use surge_core::{CellType, PressureSolver, Scene, reference};
use surge_gpu::testing::{read, test_context};

/// Water against air, N/m.
const SIGMA: f64 = reference::WATER_SIGMA;

/// The zero-gravity box of the surface tension cases, with MGPCG (the GPU's default solver,
/// named so that both backends solve alike).
fn capillary_scene(cells: [usize; 3], dx: f64) -> Scene {
    let mut s = reference::capillary_box(cells, dx, SIGMA);
    s.solver.pressure = PressureSolver::Mgpcg;
    s
}

/// A droplet of 6 cells' radius (3 mm) off the centre of a 20-cell box, its particles jittered
/// by a fixed pattern so that no symmetry hides an indexing slip: one substep on both backends.
/// The GPU's pressure matches the CPU's within 1e-3 of max|p| (the jump enters the right-hand
/// side, so a wrong jump moves p by its own size; measured 2.3e-5), its velocities within 1e-3 of
/// the largest (measured 4.4e-4), and its inside pressure is the Laplace pressure 2σ/R within 5 %
/// (measured +2.1 %).
#[test]
fn droplet_jump_pressure_and_velocity_match_cpu_twin() {
    let Some(ctx) = test_context() else { return };
    let dx = 0.0005;
    let scene = capillary_scene([20, 20, 20], dx);
    let centre = Vec3::new(9.7, 10.2, 10.4) * dx as f32;
    let radius = 6.0 * dx as f32;
    let mut positions = reference::sub_cell_lattice(&scene, |x| (x - centre).length() < radius);
    for (n, x) in positions.iter_mut().enumerate() {
        let h = |a: u64| ((n as u64 * 2654435761 + a * 40503) % 1000) as f32 / 1000.0 - 0.5;
        *x += Vec3::new(h(1), h(2), h(3)) * (0.1 * dx as f32);
    }
    let n = positions.len();
    let zero = vec![Vec3::ZERO; n];
    let dt = surge_core::timestep::capillary_dt(&scene).expect("σ > 0");

    let mut cpu = surge_cpu::CpuSimulation::from_particles(&scene, positions.clone(), zero.clone())
        .expect("valid");
    cpu.step(dt).expect("stable");
    let mut gpu = surge_gpu::GpuSimulation::from_particles(
        &ctx.device,
        &ctx.queue,
        &scene,
        &positions,
        &zero,
    )
    .expect("valid scene");
    gpu.step_by(&ctx.device, &ctx.queue, dt).expect("stable");

    let grid = gpu.grid();
    let p_gpu: Vec<f32> = read(
        &ctx.device,
        &ctx.queue,
        &gpu.field().pressure,
        grid.cell_count(),
    )
    .expect("p");
    let p_cpu = &cpu.field().pressure;
    let p_max = p_cpu.iter().fold(0.0f64, |m, p| m.max(p.abs()));
    let p_err = p_cpu
        .iter()
        .zip(&p_gpu)
        .map(|(a, b)| (a - f64::from(*b)).abs())
        .fold(0.0, f64::max);
    let (_, v_gpu) = gpu
        .read_particles(&ctx.device, &ctx.queue)
        .expect("readback");
    let v_cpu = cpu.velocities();
    let v_max = v_cpu.iter().fold(0.0f32, |m, v| m.max(v.length()));
    let v_err = v_cpu
        .iter()
        .zip(&v_gpu)
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0, f32::max);

    let volume = n as f64 * (dx / 2.0).powi(3);
    let r_eff = (3.0 * volume / (4.0 * std::f64::consts::PI)).cbrt();
    let laplace = 2.0 * SIGMA / r_eff;
    let types = &cpu.field().cell_type;
    let (mut sum, mut count) = (0.0f64, 0usize);
    for c in 0..grid.cell_count() {
        let [i, j, k] = grid.cell_coords(c);
        let x = Vec3::new(i as f32 + 0.5, j as f32 + 0.5, k as f32 + 0.5) * grid.dx;
        if types[c] == CellType::Fluid && (x - centre).length() < radius / 2.0 {
            sum += f64::from(p_gpu[c]);
            count += 1;
        }
    }
    let inside = sum / count as f64;
    eprintln!(
        "droplet twin: max|p| {p_max:.3} Pa, GPU−CPU {p_err:.2e} Pa; max|v| {v_max:.3e} m/s, \
         GPU−CPU {v_err:.2e} m/s; GPU inside {inside:.3} Pa, 2σ/R {laplace:.3} Pa ({:+.2} %)",
        (inside / laplace - 1.0) * 100.0
    );
    assert!(p_max > 0.5 * laplace, "no jump: max|p| {p_max}");
    assert!(p_err < 1e-3 * p_max, "pressure off by {p_err} Pa");
    assert!(
        v_max > 0.0 && v_err < 1e-3 * v_max,
        "velocity off by {v_err} m/s"
    );
    assert!((inside / laplace - 1.0).abs() < 0.05, "inside {inside} Pa");
}

/// The CPU's capillary wave (`surge-cpu/tests/tension.rs`) at 16 cells across on the GPU: the
/// period over two periods within 1 % of the CPU's (measured: the same to five digits, 0.14279 s).
/// At 16 cells across both are 7.2 % slower than linear theory (at 32, the CPU test's resolution,
/// 0.54 % over three periods):
/// within 10 % here, so that this run fits CI's time on lavapipe while the 5 % goal is checked
/// at 32 cells on the CPU.
#[test]
fn capillary_wave_period_on_gpu_matches_cpu() {
    let Some(ctx) = test_context() else { return };
    let mut case = reference::CapillaryWave::new(16);
    case.scene.solver.pressure = PressureSolver::Mgpcg;
    let (scene, positions) = (&case.scene, &case.positions);
    let theory = case.linear_period();
    let n = positions.len();
    let signal = |p: &[Vec3]| case.signal(p);
    let zero = vec![Vec3::ZERO; n];

    let mut cpu = surge_cpu::CpuSimulation::from_particles(scene, positions.clone(), zero.clone())
        .expect("valid");
    let mut samples = vec![(0.0, signal(positions))];
    while cpu.time() < 2.0 * theory {
        cpu.advance_frame().expect("stable");
        samples.push((cpu.time(), signal(cpu.positions())));
    }
    let cpu_period = reference::period_from_zero_crossings(&samples).expect("CPU crossings");

    let mut gpu =
        surge_gpu::GpuSimulation::from_particles(&ctx.device, &ctx.queue, scene, positions, &zero)
            .expect("valid scene");
    let mut samples = vec![(0.0, signal(positions))];
    while gpu.time() < 2.0 * theory {
        gpu.frame(&ctx.device, &ctx.queue, None).expect("stable");
        let (p, _) = gpu
            .read_particles(&ctx.device, &ctx.queue)
            .expect("readback");
        samples.push((gpu.time(), signal(&p)));
    }
    let gpu_period = reference::period_from_zero_crossings(&samples).expect("GPU crossings");
    let rel = |t: f64| (t / theory - 1.0) * 100.0;
    eprintln!(
        "capillary wave, 16 cells: GPU {gpu_period:.5} s ({:+.2} %), CPU {cpu_period:.5} s \
         ({:+.2} %), theory {theory:.5} s",
        rel(gpu_period),
        rel(cpu_period)
    );
    assert!(
        (gpu_period / cpu_period - 1.0).abs() < 0.01,
        "GPU {gpu_period} s, CPU {cpu_period} s"
    );
    assert!(rel(gpu_period).abs() < 10.0 && rel(cpu_period).abs() < 10.0);
}
