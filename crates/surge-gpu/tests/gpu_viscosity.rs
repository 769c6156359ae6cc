//! The GPU viscosity pass (`shaders/viscosity.wgsl`) against its CPU twin `surge_cpu::viscosity`
//! on random fields, and the viscous Taylor–Green decay of the whole GPU step against the analytic
//! rate.
//!
//! Run: `cargo test --release -p surge-gpu --test gpu_viscosity -- --nocapture`.

use std::time::Instant;

use glam::Vec3;
use surge_core::reference::{kinetic_energy, tank};
use surge_core::{CellType, FluidBox, Scene, Transfer, WallSlip};
use surge_gpu::buffers::{FieldBuffers, Sizes};
use surge_gpu::passes::viscosity::{SCALAR_CONVERGED, SCALAR_ITERATIONS, Viscosity};
use surge_gpu::testing::{params_uniform, read, test_context};
use surge_gpu::{GpuContext, GpuSimulation};

/// Deterministic pseudo-random values in [-1, 1).
fn noise(n: usize, seed: u64) -> Vec<f32> {
    (0..n)
        .map(|i| surge_cpu::seed::jitter(seed, i as u64, 0, 0) * 2.0 - 1.0)
        .collect()
}

/// Random cell types: about 45 % air, 45 % fluid, 10 % solid (u32 codes as on the GPU).
fn random_cell_types(n: usize, seed: u64) -> Vec<u32> {
    (0..n)
        .map(|i| {
            let r = surge_cpu::seed::jitter(seed, i as u64, 1, 0);
            if r < 0.1 {
                2
            } else if r < 0.55 {
                0
            } else {
                1
            }
        })
        .collect()
}

fn cpu_cell_types(types: &[u32]) -> Vec<CellType> {
    types
        .iter()
        .map(|&t| match t {
            0 => CellType::Air,
            1 => CellType::Fluid,
            _ => CellType::Solid,
        })
        .collect()
}

/// One GPU solve of the pass on `scene`'s grid with the given field; returns the velocities and
/// the (iterations, converged) words.
fn gpu_solve(
    ctx: &GpuContext,
    scene: &Scene,
    dt: f32,
    types: &[u32],
    velocity: &[f32],
) -> (Vec<f32>, u32, u32) {
    let grid = scene.grid();
    let sizes = Sizes::new(&grid, 0);
    let field = FieldBuffers::new(&ctx.device, &sizes);
    let params = params_uniform(
        &ctx.device,
        &ctx.queue,
        &surge_gpu::gpu_params(scene, &grid, 0, dt),
    );
    ctx.queue
        .write_buffer(&field.velocity, 0, bytemuck::cast_slice(velocity));
    ctx.queue
        .write_buffer(&field.cell_type, 0, bytemuck::cast_slice(types));
    let ph = &scene.physics;
    let pass = Viscosity::new(
        &ctx.device,
        &params,
        &field,
        sizes.faces as u32,
        ph.viscosity,
        ph.viscous_walls,
        scene.solver.tolerance,
    );
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    pass.record(&mut encoder, scene.solver.max_iterations);
    ctx.queue.submit([encoder.finish()]);
    let v: Vec<f32> =
        read(&ctx.device, &ctx.queue, &field.velocity, velocity.len()).expect("readback");
    let words: Vec<u32> = read(&ctx.device, &ctx.queue, &pass.buffers.scalars, 4).expect("scalars");
    (v, words[SCALAR_ITERATIONS], words[SCALAR_CONVERGED])
}

/// The pass against the CPU twin on random cell types (air, fluid and solid cells, so every
/// boundary rule is met) and random velocities, with no-slip and free-slip walls, on an awkward
/// 13×7×5 grid and on a 41×40×15 grid whose 74 k faces need a reduction level beyond the first.
/// Both solve to a relative residual of 1e-6 (the GPU in f32, the CPU in f64); with
/// α = νΔt/Δx² = 2 the condition number is below 1 + 24α, so the solutions agree to
/// 50·1e-6 of max |u|. Twice the same bits on the GPU.
#[test]
fn viscosity_pass_matches_cpu_twin() {
    let Some(ctx) = test_context() else { return };
    let start = Instant::now();
    for (dims, walls) in [
        ([13, 7, 5], WallSlip::NoSlip),
        ([13, 7, 5], WallSlip::FreeSlip),
        ([41, 40, 15], WallSlip::NoSlip),
    ] {
        let dx = 0.01;
        let mut scene = Scene::dam_break();
        scene.domain.size = dims.map(|n| n as f64 * dx);
        scene.domain.cell_size = dx;
        scene.fluid = vec![FluidBox {
            min: [0.0; 3],
            max: [dx; 3],
        }];
        scene.physics.viscosity = 0.02;
        scene.physics.viscous_walls = walls;
        scene.solver.tolerance = 1e-6;
        scene.solver.max_iterations = 200;
        let dt = 0.01f32;
        let grid = scene.grid();
        let total: usize = (0..3).map(|a| grid.face_count(a)).sum();
        let types = random_cell_types(grid.cell_count(), 7);
        let velocity = noise(total, 3);

        let (gpu, iterations, converged) = gpu_solve(&ctx, &scene, dt, &types, &velocity);
        let (again, _, _) = gpu_solve(&ctx, &scene, dt, &types, &velocity);
        assert_eq!(
            gpu.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            again.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            "{dims:?}: not deterministic"
        );
        assert_eq!(converged, 1, "{dims:?} {walls:?}: {iterations} iterations");
        assert!(iterations > 0);

        let mut cpu = [0, 1, 2].map(|a| {
            let base: usize = (0..a).map(|b| grid.face_count(b)).sum();
            velocity[base..base + grid.face_count(a)].to_vec()
        });
        let settings = surge_cpu::viscosity::ViscositySettings {
            viscosity: scene.physics.viscosity,
            dt: f64::from(dt),
            walls,
            tolerance: 1e-10,
            max_iterations: 1000,
        };
        let report = surge_cpu::viscosity::apply_viscosity(
            &grid,
            &cpu_cell_types(&types),
            &settings,
            &mut cpu,
            &mut Default::default(),
        );
        assert!(report.converged, "{report:?}");
        let cpu = cpu.concat();
        let scale = velocity
            .iter()
            .fold(0.0f64, |m, &x| m.max(f64::from(x).abs()));
        let (mut worst, mut changed) = (0.0f64, 0usize);
        for ((&g, &c), &u) in gpu.iter().zip(&cpu).zip(&velocity) {
            worst = worst.max(f64::from(g - c).abs());
            changed += usize::from(c != u);
        }
        eprintln!(
            "viscosity twin {dims:?} {walls:?}: {iterations} GPU iterations, {} CPU, max |Δ| {:.2e} of max |u|, {changed} of {total} faces changed",
            report.iterations,
            worst / scale
        );
        assert!(
            changed > total / 4,
            "the solve changed only {changed} faces"
        );
        assert!(
            worst <= 50e-6 * scale,
            "{dims:?} {walls:?}: GPU and CPU differ by {worst}"
        );
    }
    eprintln!("viscosity twin: {:.1} s", start.elapsed().as_secs_f64());
}

/// The viscous Taylor–Green vortex of `crates/surge-cpu/tests/viscosity.rs` (24×24×1 cells,
/// free-slip box full of liquid, pure FLIP, ν = 1e-3 m²/s, 40 substeps of 0.05 s) on the GPU: the
/// velocity decay rate fitted to ln(kinetic energy) matches 2νk² within 5 %, as on the CPU.
#[test]
fn taylor_green_decays_at_the_analytic_rate_on_the_gpu() {
    let Some(ctx) = test_context() else { return };
    let start = Instant::now();
    let (n, l, nu) = (24usize, 0.24f64, 1e-3);
    let dx = l / n as f64;
    let mut scene = tank([l, l, dx], dx, [l, l, dx]);
    scene.physics.gravity = [0.0; 3];
    scene.physics.viscosity = nu;
    scene.physics.viscous_walls = WallSlip::FreeSlip;
    scene.solver.transfer = Transfer::Flip;
    scene.solver.flip_ratio = 1.0;
    // f32 solves: 1e-6 is within reach; a cap of 100 keeps the idle recorded dispatches few.
    scene.solver.tolerance = 1e-6;
    scene.solver.max_iterations = 100;
    // One substep of 0.05 s per frame: the CFL step Δx/U = 1 s is far longer.
    scene.time.fps = 20.0;
    let k = (std::f64::consts::PI / l) as f32;
    let positions = surge_cpu::seed::seed_particles(&scene);
    let velocities: Vec<Vec3> = positions
        .iter()
        .map(|&x| {
            0.01 * Vec3::new(
                (k * x.x).sin() * (k * x.y).cos(),
                -(k * x.x).cos() * (k * x.y).sin(),
                0.0,
            )
        })
        .collect();
    let (device, queue) = (&ctx.device, &ctx.queue);
    let mut sim = GpuSimulation::from_particles(device, queue, &scene, &positions, &velocities)
        .expect("valid");
    let mut samples = vec![(0.0, kinetic_energy(&velocities).ln())];
    for f in 1..=40u32 {
        let s = sim.frame(device, queue, None).expect("stable");
        assert_eq!(s.substeps, 1);
        assert!(s.viscosity_iterations > 0, "frame {f}: {s:?}");
        let (_, v) = sim.read_particles(device, queue).expect("readback");
        samples.push((f64::from(f) * 0.05, kinetic_energy(&v).ln()));
    }
    let nf = samples.len() as f64;
    let (mx, my) = samples
        .iter()
        .fold((0.0, 0.0), |(a, b), &(x, y)| (a + x / nf, b + y / nf));
    let (sxy, sxx) = samples.iter().fold((0.0, 0.0), |(a, b), &(x, y)| {
        (a + (x - mx) * (y - my), b + (x - mx) * (x - mx))
    });
    let rate = -0.5 * sxy / sxx;
    let kk = std::f64::consts::PI / l;
    let want = 2.0 * nu * kk * kk;
    let err = (rate / want - 1.0).abs();
    eprintln!(
        "GPU Taylor–Green 24²: rate {rate:.5} 1/s, 2νk² = {want:.5} 1/s, off by {:.2} % ({:.1} s)",
        err * 100.0,
        start.elapsed().as_secs_f64()
    );
    assert!(err < 0.05, "rate {rate} vs {want}");
}

/// Honey (ν = 1 m²/s) at the normal CFL step on the GPU (νΔt/Δx² ≈ 10², where explicit diffusion
/// needs ≤ 1/6): a block dropped onto the floor never outruns free fall and stays finite.
#[test]
fn honey_is_stable_at_the_cfl_step_on_the_gpu() {
    let Some(ctx) = test_context() else { return };
    let mut scene = tank([0.16, 0.16, 0.04], 0.01, [0.16, 0.16, 0.04]);
    scene.fluid[0].min = [0.04, 0.08, 0.0];
    scene.fluid[0].max = [0.12, 0.14, 0.04];
    scene.physics.viscosity = 1.0;
    scene.solver.max_iterations = 200;
    scene.time.fps = 30.0;
    let (device, queue) = (&ctx.device, &ctx.queue);
    let mut sim = GpuSimulation::new(device, queue, &scene).expect("valid");
    for f in 1..=6u32 {
        let s = sim.frame(device, queue, None).expect("stable");
        let free_fall = 9.81 * f64::from(f) / 30.0;
        assert!(s.viscosity_iterations > 0, "frame {f}: {s:?}");
        assert!(
            s.max_speed.is_finite() && s.max_speed <= 1.01 * free_fall + 1e-3,
            "frame {f}: {} m/s",
            s.max_speed
        );
    }
}
