//! Criterion benchmarks of the CPU backend's hot passes (advect, P2G, pressure solve, the
//! ghost-fluid surface's level set and solve, extrapolate, G2P) on the state of the `peer64` dam break (`benches/peer64.toml`, a copy of the shared
//! `bench/peer64.toml`: 62×30×30 cells, 54 000 particles) after its first two frames.
//!
//! `cargo bench -p surge-cpu --bench passes` (rayon's global pool, one thread per core unless
//! `RAYON_NUM_THREADS` says otherwise). Each benchmark runs one pass on copies of the simulation's
//! own arrays; the inputs a pass overwrites are restored before every iteration, outside the timing.

use std::path::Path;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use surge_core::{CellType, Scene, Transfer};
use surge_cpu::CpuSimulation;
use surge_cpu::advect::advect_particles;
use surge_cpu::bin::{CellBins, bin_particles};
use surge_cpu::boundary::enforce_solid_boundary;
use surge_cpu::divergence::pressure_rhs;
use surge_cpu::extrapolate::extrapolate_velocity;
use surge_cpu::forces::apply_gravity;
use surge_cpu::g2p::{G2pSettings, grid_to_particles};
use surge_cpu::p2g::{P2gParticles, particles_to_grid};
use surge_cpu::pressure::{PoissonSystem, SolveParams, SolverWorkspace, solve};
use surge_cpu::project::subtract_pressure_gradient;

/// Frames simulated before the passes are measured: the column has started to fall, so the grid
/// holds moving liquid and the pressure solve does real work.
const WARM_FRAMES: u32 = 2;

/// The peer64 scene and its simulation after [`WARM_FRAMES`] frames.
fn state() -> (Scene, CpuSimulation) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/peer64.toml");
    let scene =
        surge_core::load_scene(&path, None).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut sim = CpuSimulation::new(&scene).expect("peer64 is a valid scene");
    for _ in 0..WARM_FRAMES {
        sim.advance_frame().expect("peer64 runs stably");
    }
    (scene, sim)
}

fn passes(c: &mut Criterion) {
    let (scene, sim) = state();
    let grid = sim.grid();
    let field = sim.field();
    let particles = sim.particles();
    let dt = 1.0 / scene.time.fps / surge_core::timestep::frame_substeps(&scene, sim.max_speed());
    let solver = &scene.solver;
    assert_ne!(
        solver.transfer,
        Transfer::Apic,
        "the benchmark passes no affine vectors"
    );
    let mut bins = CellBins::default();
    bin_particles(&grid, &particles.positions, &mut bins);

    // The substep's pressure system from the saved (post-P2G) grid: gravity, walls, divergence.
    let gravity = scene.physics.gravity.map(|g| g as f32);
    let mut forced = field.velocity_old.clone();
    apply_gravity(gravity, dt as f32, &field.weight, &mut forced);
    enforce_solid_boundary(&grid, &field.cell_type, &mut forced);
    let mut rhs = Vec::new();
    let density = scene.physics.density;
    pressure_rhs(&grid, &forced, &field.cell_type, density, dt, &mut rhs);
    let system = PoissonSystem::from_cell_types(&grid, &field.cell_type);
    let params = SolveParams {
        method: solver.pressure,
        tolerance: solver.tolerance,
        max_iterations: solver.max_iterations,
        sor_omega: solver.sor_omega,
    };
    let mut work = SolverWorkspace::default();
    let mut pressure = field.pressure.clone();
    let report = solve(&system, &rhs, &mut pressure, &params, &mut work);
    assert!(
        report.converged,
        "the benchmark's solve converges: {report:?}"
    );
    // Projected velocities and their known-face flags: extrapolation's input.
    let mut projected = forced.clone();
    let mut known = field.valid.clone();
    subtract_pressure_gradient(
        &grid,
        &field.cell_type,
        &pressure,
        dt,
        density,
        &mut projected,
        &mut known,
    );
    let fluid = field
        .cell_type
        .iter()
        .filter(|&&t| t == CellType::Fluid)
        .count();
    eprintln!(
        "peer64 after {WARM_FRAMES} frames: {} particles, {} fluid cells, dt {:.3} ms, {} {:?} iterations",
        particles.positions.len(),
        fluid,
        dt * 1e3,
        report.iterations,
        solver.pressure
    );

    let mut group = c.benchmark_group("peer64");
    group.sample_size(20);
    group.bench_function("advect", |b| {
        b.iter_batched_ref(
            || particles.positions.clone(),
            |positions| advect_particles(&grid, &field.velocity, dt as f32, positions),
            BatchSize::LargeInput,
        );
    });
    let mut velocity = field.velocity.clone();
    let mut weight = field.weight.clone();
    group.bench_function("p2g", |b| {
        b.iter(|| {
            particles_to_grid(
                &grid,
                solver.kernel,
                P2gParticles {
                    positions: &particles.positions,
                    velocities: &particles.velocities,
                    affine: None,
                },
                &bins,
                &mut velocity,
                &mut weight,
            );
        });
    });
    group.bench_function("pressure", |b| {
        b.iter_batched_ref(
            || field.pressure.clone(),
            |p| solve(&system, &rhs, p, &params, &mut work),
            BatchSize::LargeInput,
        );
    });
    // The ghost-fluid surface (`solver.free_surface = "ghost_fluid"`, the default; `pressure`
    // above solves the cell-centre system): its per-substep level set and diagonal, and the solve
    // of the system with that diagonal.
    let ppc = solver.particles_per_cell;
    let mut phi = Vec::new();
    group.bench_function("ghost_level_set", |b| {
        b.iter(|| {
            surge_cpu::ghost::cell_phi(
                &grid,
                &field.cell_type,
                &particles.positions,
                &bins,
                ppc,
                &mut phi,
            );
        });
    });
    let mut ghost_system = system.clone();
    surge_cpu::ghost::add_ghost_diagonal(&mut ghost_system, &grid, &field.cell_type, &phi, None);
    group.bench_function("pressure_ghost_fluid", |b| {
        b.iter_batched_ref(
            || field.pressure.clone(),
            |p| solve(&ghost_system, &rhs, p, &params, &mut work),
            BatchSize::LargeInput,
        );
    });
    let layers = scene.time.cfl.ceil() as u32 + 2;
    let mut scratch = surge_cpu::extrapolate::ExtrapolateScratch::default();
    group.bench_function("extrapolate", |b| {
        b.iter_batched_ref(
            || (projected.clone(), known.clone()),
            |(v, ok)| extrapolate_velocity(&grid, layers, v, ok, &mut scratch),
            BatchSize::LargeInput,
        );
    });
    let settings = G2pSettings {
        transfer: solver.transfer,
        flip_ratio: solver.flip_ratio as f32,
        kernel: solver.kernel,
    };
    group.bench_function("g2p", |b| {
        b.iter_batched_ref(
            || particles.velocities.clone(),
            |v| {
                grid_to_particles(
                    &grid,
                    settings,
                    &field.velocity,
                    &field.velocity_old,
                    &particles.positions,
                    v,
                    None,
                );
            },
            BatchSize::LargeInput,
        );
    });
    group.finish();
}

criterion_group!(benches, passes);
criterion_main!(benches);
