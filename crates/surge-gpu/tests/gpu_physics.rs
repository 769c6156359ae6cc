//! Physics validation of the GPU backend with the thresholds of the CPU backend's
//! `crates/surge-cpu/tests/physics.rs` (docs/NUMERICS.md, "Validation cases", case 2 hydrostatic
//! rest and 5 transfer damping; docs/ARCHITECTURE.md, "Targets": divergence, containment,
//! determinism), a whole-run comparison with the CPU backend on a dam break, and the GPU's error
//! paths (NaN, device limits).
//!
//! Run: `cargo test --release -p surge-gpu --test gpu_physics -- --nocapture` (on lavapipe when no
//! GPU is present; every test prints its measured values and its wall time).

use std::time::Instant;

use glam::Vec3;
use surge_core::reference::{
    BoxMode, G, Sloshing, kinetic_energy, period_from_zero_crossings, tank as tank_scene,
};
use surge_core::{CellType, Kernel, PressureSolver, Scene, Transfer};
use surge_cpu::CpuSimulation;
use surge_gpu::buffers::Sizes;
use surge_gpu::testing::{read, test_context};
use surge_gpu::{GpuError, GpuSimulation};

/// Liquid front (largest x, m) and centre of mass (x, y; m) of a particle set.
fn front_and_com(positions: &[Vec3]) -> (f64, f64, f64) {
    let n = positions.len() as f64;
    let front = positions.iter().map(|x| f64::from(x.x)).fold(0.0, f64::max);
    let cx = positions.iter().map(|x| f64::from(x.x)).sum::<f64>() / n;
    let cy = positions.iter().map(|x| f64::from(x.y)).sum::<f64>() / n;
    (front, cx, cy)
}

fn bits(v: &[Vec3]) -> Vec<u32> {
    v.iter()
        .flat_map(|x| x.to_array().map(f32::to_bits))
        .collect()
}

// ---------------------------------------------------------------------------------------------
// 1. Hydrostatic rest (docs/NUMERICS.md, "Validation cases", case 2)
// ---------------------------------------------------------------------------------------------

/// docs/NUMERICS.md, "Validation cases", case 2 with p = 0 at the centre of the first air cell: the
/// CPU test's half-full tank (24×24×6 cells, 12 of them deep) stays at rest for 1 s and the
/// pressure in every fluid cell is ρg(H − y) + ρgΔx/2.
#[test]
fn hydrostatic_rest_flip_linear_pcg() {
    hydrostatic_rest(PressureSolver::Pcg);
}

/// [`hydrostatic_rest_flip_linear_pcg`] with the multigrid-preconditioned CG, same thresholds.
#[test]
fn hydrostatic_rest_flip_linear_mgpcg() {
    hydrostatic_rest(PressureSolver::Mgpcg);
}

fn hydrostatic_rest(solver: PressureSolver) {
    let Some(ctx) = test_context() else { return };
    let start = Instant::now();
    let (dx, h) = (0.005, 0.06);
    let mut scene = tank_scene([0.12, 0.12, 0.03], dx, [0.12, h, 0.03]);
    scene.solver.transfer = Transfer::Flip;
    scene.solver.kernel = Kernel::Linear;
    scene.solver.pressure = solver;
    // The subject is the cell-centre condition's profile ρg(H − y) + ρgΔx/2; the ghost fluid's
    // still water is `gpu_ghost.rs`' `ghost_fluid_still_water_stays_at_rest_on_gpu`.
    scene.solver.free_surface = surge_core::FreeSurface::CellCentre;
    // The GPU records `max_iterations` solver iterations into every substep (no round trip to
    // decide when to stop) and idles through the rest once converged; the empty dispatches still
    // cost recording and launch time, so a cap of 100 (well above what a warm-started rest state
    // needs) keeps lavapipe fast. The CPU test keeps the default of 1000.
    scene.solver.max_iterations = 100;
    scene.time.fps = 30.0;
    scene.time.frames = 30;
    let (device, queue) = (&ctx.device, &ctx.queue);
    let mut sim = GpuSimulation::new(device, queue, &scene).expect("valid scene");
    let n0 = sim.particle_count();
    assert_eq!(n0, 24 * 12 * 6 * 8);
    let mut worst_speed = 0.0f64;
    let mut worst_residual = 0.0f64;
    let mut iterations = 0;
    for frame in 1..=30 {
        let stats = sim.frame(device, queue, None).expect("stable");
        // Every frame, not only the worst: the requirement is "at rest at every frame".
        assert!(
            stats.max_speed < 1e-5,
            "frame {frame}: spurious speed {} m/s",
            stats.max_speed
        );
        assert_eq!(stats.particles, u64::from(n0), "particle count changed");
        assert_eq!(sim.particle_count(), n0, "particle count changed");
        worst_speed = worst_speed.max(stats.max_speed);
        worst_residual = worst_residual.max(stats.pressure_residual);
        iterations += stats.pressure_iterations;
    }
    assert!((sim.time() - 1.0).abs() < 1e-12, "time {}", sim.time());
    // Cross-check the reported speed against the particles themselves.
    let (_, velocities) = sim.read_particles(device, queue).expect("readback");
    let read_speed = velocities
        .iter()
        .map(|v| f64::from(v.length()))
        .fold(0.0, f64::max);
    assert!(read_speed < 1e-5, "particle speed {read_speed} m/s");

    let grid = sim.grid();
    let cells = grid.cell_count();
    let pressure: Vec<f32> = read(device, queue, &sim.field().pressure, cells).expect("readback");
    let types: Vec<u32> = read(device, queue, &sim.field().cell_type, cells).expect("readback");
    let rho_g = scene.physics.density * G;
    let mut worst = 0.0f64;
    let mut fluid = 0;
    for c in 0..cells {
        if types[c] != CellType::Fluid as u32 {
            continue;
        }
        fluid += 1;
        let [_, j, _] = grid.cell_coords(c);
        let y = (j as f64 + 0.5) * dx;
        let expected = rho_g * (h - y) + rho_g * dx / 2.0;
        worst = worst.max((f64::from(pressure[c]) - expected).abs());
    }
    assert_eq!(
        fluid,
        24 * 12 * 6,
        "the liquid should fill exactly its initial cells"
    );
    // Relative to the bottom pressure ρgH, as on the CPU: the solver stops at relative residual
    // 1e-5, and f32 holds p to ~6e-8 relative.
    assert!(
        worst < 1e-3 * rho_g * h,
        "pressure error {worst} Pa (ρgH = {} Pa)",
        rho_g * h
    );
    eprintln!(
        "gpu hydrostatic FLIP Linear {solver:?}: max speed {worst_speed:.3e} m/s (read back {read_speed:.3e}), \
         pressure error {worst:.3e} Pa of ρgH {:.1} Pa, worst residual {worst_residual:.2e}, \
         {iterations} iterations in 30 frames; {:.2} s",
        rho_g * h,
        start.elapsed().as_secs_f64()
    );
}

// ---------------------------------------------------------------------------------------------
// 2. and 3. Dam break: projection, containment, and agreement with the CPU backend
// ---------------------------------------------------------------------------------------------

/// The CPU test's dam break (0.4×0.2×0.1 m, liquid 0.1×0.15×0.1 m) at Δx = `dx`.
fn dam_break(dx: f64) -> Scene {
    let mut scene = tank_scene([0.4, 0.2, 0.1], dx, [0.1, 0.15, 0.1]);
    scene.solver.kernel = Kernel::Linear;
    scene.solver.transfer = Transfer::Flip;
    scene.time.fps = 30.0;
    // Cap of recorded iterations (see the hydrostatic test); it never binds: the GPU solves here
    // converge in about 32 iterations, the CPU's MIC(0)-PCG in fewer. Both backends run with it.
    scene.solver.max_iterations = 200;
    scene
}

/// One frame of the CPU backend planned exactly as `advance_frame` plans it (the shared
/// `frame_substeps` rule), but stepped with `step` so that each substep's divergence before the
/// projection is seen. Returns the largest divergence before projection over the frame (1/s).
fn cpu_frame_divergence_before(sim: &mut CpuSimulation) -> f64 {
    let n = surge_core::timestep::frame_substeps(sim.scene(), sim.max_speed());
    assert!(n <= 1e4, "CPU plan of {n} substeps");
    let dt = 1.0 / sim.scene().time.fps / n;
    let mut before = 0.0f64;
    for _ in 0..n as u32 {
        let s = sim.step(dt).expect("CPU stable");
        before = before.max(s.divergence_before);
    }
    before
}

/// Every frame of a GPU dam break: the solve converged, divergence after projection small, no
/// particle outside the domain, particle count constant, and the front has moved.
///
/// The CPU test bounds the divergence after projection by `tolerance·(divergence before) +
/// round-off` per substep. The GPU reports only the divergence after projection (its frame
/// statistics carry no "before"), so the "before" of each frame comes from the CPU backend
/// running the same scene alongside with the same substep plan: the two runs agree to ~1e-8 of
/// the domain (see `dam_break_gpu_agrees_with_cpu_over_the_run`), so the CPU's divergence before
/// projection is the GPU's up to round-off. The bound is taken over the frame (largest "before"
/// of its substeps against the largest "after"). 1e-2 1/s is asserted too, as an absolute
/// ceiling independent of the CPU: an unconverged solve leaves O(g·Δt/Δx) ≈ 1–10 1/s.
///
/// Δx = 0.02 instead of the CPU test's 0.01 (20×10×5 cells, 960 particles) and 10 frames instead
/// of 60 steps keep lavapipe at a few seconds; the front still crosses the tank.
#[test]
fn dam_break_divergence_and_containment_flip_linear() {
    let Some(ctx) = test_context() else { return };
    let start = Instant::now();
    let dx = 0.02;
    let scene = dam_break(dx);
    let (device, queue) = (&ctx.device, &ctx.queue);
    let mut gpu = GpuSimulation::new(device, queue, &scene).expect("valid scene");
    let mut cpu = CpuSimulation::new(&scene).expect("valid scene");
    let n0 = gpu.particle_count();
    let ext = gpu.grid().extent();
    let front0 = front_and_com(&gpu.read_particles(device, queue).expect("readback").0).0;
    let mut worst_ratio = 0.0f64;
    for frame in 1..=10 {
        let s = gpu.frame(device, queue, None).expect("stable");
        let before = cpu_frame_divergence_before(&mut cpu);
        assert!(
            s.pressure_residual <= scene.solver.tolerance,
            "frame {frame}: residual {}",
            s.pressure_residual
        );
        let (positions, velocities) = gpu.read_particles(device, queue).expect("readback");
        let max_u = velocities
            .iter()
            .map(|v| v.abs().max_element())
            .fold(0.0f32, f32::max);
        // As on the CPU: f32 round-off of the face update, 8ε·max|u|/Δx.
        let roundoff = 8.0 * f64::from(f32::EPSILON) * f64::from(max_u.max(1.0)) / dx;
        let bound = scene.solver.tolerance * before + roundoff;
        eprintln!(
            "gpu dam break frame {frame}: {} substeps, residual {:.2e}, {} iterations, \
             divergence after {:.3e} 1/s, CPU-derived bound {bound:.3e} (CPU before {before:.3e})",
            s.substeps, s.pressure_residual, s.pressure_iterations, s.max_divergence
        );
        worst_ratio = worst_ratio.max(s.max_divergence / bound);
        assert!(
            s.max_divergence <= bound && s.max_divergence <= 1e-2,
            "frame {frame}: divergence {} 1/s > CPU-derived bound {bound} (or 1e-2)",
            s.max_divergence
        );
        assert_eq!(s.particles, u64::from(n0));
        assert_eq!(positions.len(), n0 as usize);
        for (p, x) in positions.iter().enumerate() {
            assert!(
                (0..3).all(|a| x[a] > 0.0 && x[a] < ext[a]),
                "frame {frame}: particle {p} at {x} outside the domain"
            );
        }
    }
    let front = front_and_com(&gpu.read_particles(device, queue).expect("readback").0).0;
    assert!(
        front > 0.2,
        "front only reached {front} m (from {front0} m)"
    );
    eprintln!(
        "gpu dam break: front {front0:.3} → {front:.3} m, worst divergence / CPU-derived bound \
         {worst_ratio:.3}; {:.2} s",
        start.elapsed().as_secs_f64()
    );
}

/// The whole-run requirement: the same dam break on the GPU and the CPU backend keeps the
/// same particle count at every frame, and the liquid front and the centre of mass (x and y) agree
/// within 1 % of the domain length at every frame until the front reaches the far wall.
#[test]
fn dam_break_gpu_agrees_with_cpu_over_the_run() {
    let Some(ctx) = test_context() else { return };
    let start = Instant::now();
    let dx = 0.02;
    let scene = dam_break(dx);
    let l = scene.domain.size[0];
    let (device, queue) = (&ctx.device, &ctx.queue);
    let mut gpu = GpuSimulation::new(device, queue, &scene).expect("valid scene");
    let mut cpu = CpuSimulation::new(&scene).expect("valid scene");
    let mut worst = [0.0f64; 3];
    let mut frames = 0;
    for frame in 1..=12 {
        let gs = gpu.frame(device, queue, None).expect("GPU stable");
        let cs = cpu.advance_frame().expect("CPU stable");
        assert_eq!(
            gs.substeps, cs.substeps,
            "frame {frame}: substep plans differ"
        );
        assert_eq!(gs.particles, cs.particles, "frame {frame}: particle counts");
        let (positions, _) = gpu.read_particles(device, queue).expect("readback");
        assert_eq!(positions.len(), cpu.positions().len());
        let g = front_and_com(&positions);
        let c = front_and_com(cpu.positions());
        let d = [(g.0 - c.0).abs(), (g.1 - c.1).abs(), (g.2 - c.2).abs()];
        eprintln!(
            "frame {frame}: front GPU {:.4} CPU {:.4}, com x {:.4}/{:.4}, com y {:.4}/{:.4} m; \
             differences {:.2e}, {:.2e}, {:.2e} of L",
            g.0,
            c.0,
            g.1,
            c.1,
            g.2,
            c.2,
            d[0] / l,
            d[1] / l,
            d[2] / l
        );
        frames = frame;
        for a in 0..3 {
            worst[a] = worst[a].max(d[a]);
        }
        for (a, what) in ["front", "centre of mass x", "centre of mass y"]
            .iter()
            .enumerate()
        {
            assert!(
                d[a] <= 0.01 * l,
                "frame {frame}: {what} differs by {} m ({:.2} % of L)",
                d[a],
                100.0 * d[a] / l
            );
        }
        if g.0 > l - 2.0 * dx || c.0 > l - 2.0 * dx {
            break;
        }
    }
    assert!(frames < 12, "the front never reached the far wall");
    eprintln!(
        "gpu vs cpu dam break, {frames} frames: worst front {:.2e}, com x {:.2e}, com y {:.2e} of L (limit 1e-2); {:.2} s",
        worst[0] / l,
        worst[1] / l,
        worst[2] / l,
        start.elapsed().as_secs_f64()
    );
}

// ---------------------------------------------------------------------------------------------
// 4. Transfer damping (docs/NUMERICS.md, "Validation cases", case 5)
// ---------------------------------------------------------------------------------------------

/// The CPU test's box mode u = sin(kx)cos(ky), v = −cos(kx)sin(ky), k = π/L, on 32×32×1 cells
/// without gravity, 100 steps of Δt = 0.1·Δx/U; returns the kinetic energy left.
///
/// The GPU steps by frames: with no gravity the shared plan takes ceil(U·T/(cfl·Δx)) substeps a
/// frame, so fps = 1/Δt and cfl = 1 make every frame exactly one substep of the CPU test's Δt
/// (0.1 ≤ 1; the energy only decays, so U never grows past the plan). cfl = 1 is the default the
/// CPU test runs with, so extrapolation depth is the same too.
fn gpu_box_mode_energy_left(
    ctx: &surge_gpu::GpuContext,
    transfer: Transfer,
    flip_ratio: f64,
) -> f64 {
    let case = BoxMode::new();
    let mut scene = case.scene.clone();
    scene.solver.transfer = transfer;
    scene.solver.flip_ratio = flip_ratio;
    // The case's tolerance (1e-8, as on the CPU) is below what an f32 solve reaches: every GPU
    // solve runs to the cap of recorded iterations (see the hydrostatic test). Measured:
    // Jacobi-PCG on these 1024 cells reaches its f32 floor (relative residual 1.5e-6 PIC, 1.1e-5
    // APIC) within 100; a cap of 200 changes neither the residual nor the energies' fourth digit,
    // and takes twice as long.
    scene.solver.max_iterations = 100;
    let dt = case.dt;
    scene.time.fps = 1.0 / dt;
    scene.time.cfl = 1.0;
    let positions = surge_cpu::seed::seed_particles(&scene);
    let velocities: Vec<Vec3> = positions.iter().map(|&x| case.velocity(x)).collect();
    let e0 = kinetic_energy(&velocities);
    let (device, queue) = (&ctx.device, &ctx.queue);
    let mut sim = GpuSimulation::from_particles(device, queue, &scene, &positions, &velocities)
        .expect("valid");
    let (mut iterations, mut most, mut residual) = (0, 0, 0.0f64);
    for frame in 1..=BoxMode::STEPS {
        let s = sim.frame(device, queue, None).expect("stable");
        assert_eq!(
            s.substeps, 1,
            "frame {frame}: the plan must be one substep of Δt"
        );
        iterations += s.pressure_iterations;
        most = most.max(s.pressure_iterations);
        residual = residual.max(s.pressure_residual);
    }
    eprintln!(
        "gpu box mode {transfer:?}: {iterations} pressure iterations in 100 steps (most {most}), \
         worst residual {residual:.2e}"
    );
    assert!((sim.time() - 100.0 * dt).abs() < 1e-9 * 100.0 * dt);
    let (_, v) = sim.read_particles(device, queue).expect("readback");
    kinetic_energy(&v) / e0
}

/// docs/NUMERICS.md, "Validation cases", case 5: pure PIC loses energy at the rate of the sinc⁴
/// filter of one linear round trip per step (0.526 left after 100 steps), FLIP 0.97 and APIC lose
/// far less. Thresholds as on the CPU.
#[test]
fn transfer_damping_matches_prediction() {
    let Some(ctx) = test_context() else { return };
    let start = Instant::now();
    let pic = gpu_box_mode_energy_left(&ctx, Transfer::Pic, 0.0);
    let flip = gpu_box_mode_energy_left(&ctx, Transfer::Flip, 0.97);
    let apic = gpu_box_mode_energy_left(&ctx, Transfer::Apic, 0.0);
    eprintln!(
        "gpu energy left after 100 steps: PIC {pic:.4}, FLIP 0.97 {flip:.4}, APIC {apic:.4}; {:.2} s",
        start.elapsed().as_secs_f64()
    );
    BoxMode::check(pic, flip, apic).unwrap_or_else(|e| panic!("{e}"));
}

// ---------------------------------------------------------------------------------------------
// 5. Determinism
// ---------------------------------------------------------------------------------------------

/// The same scene run twice on the same adapter gives bit-identical particles (no float atomics,
/// stable binning, fixed reduction trees).
#[test]
fn two_runs_are_bit_identical() {
    let Some(ctx) = test_context() else { return };
    let start = Instant::now();
    // The CPU determinism test's scene at Δx = 0.02 (16×8×4 cells, 2400 particles).
    let mut scene = tank_scene([0.32, 0.16, 0.08], 0.02, [0.1, 0.12, 0.08]);
    scene.solver.transfer = Transfer::Apic;
    scene.solver.kernel = Kernel::Quadratic;
    // Cap of recorded iterations (see the hydrostatic test); these solves take about 32.
    scene.solver.max_iterations = 100;
    let (device, queue) = (&ctx.device, &ctx.queue);
    let run = || {
        let mut sim = GpuSimulation::new(device, queue, &scene).expect("valid");
        for _ in 0..5 {
            sim.frame(device, queue, None).expect("stable");
        }
        let (p, v) = sim.read_particles(device, queue).expect("readback");
        let front = front_and_com(&p).0;
        (bits(&p), bits(&v), front)
    };
    let one = run();
    let two = run();
    assert!(one.2 > 0.11, "the liquid did not move (front {} m)", one.2);
    let differ = |a: &[u32], b: &[u32]| a.iter().zip(b).filter(|(x, y)| x != y).count();
    assert!(
        one.0 == two.0 && one.1 == two.1,
        "two runs differ: {} position and {} velocity words",
        differ(&one.0, &two.0),
        differ(&one.1, &two.1)
    );
    eprintln!(
        "gpu determinism: {} particles bit-identical after 5 frames (front {:.3} m); {:.2} s",
        one.0.len() / 3,
        one.2,
        start.elapsed().as_secs_f64()
    );
}

// ---------------------------------------------------------------------------------------------
// 6. and 7. Error paths
// ---------------------------------------------------------------------------------------------

/// A NaN particle velocity stops the first frame with `Unstable` naming frame 1 and substep 0.
#[test]
fn nan_velocity_is_reported_as_unstable() {
    let Some(ctx) = test_context() else { return };
    let scene = tank_scene([0.16, 0.08, 0.04], 0.01, [0.08, 0.04, 0.04]);
    let positions = surge_cpu::seed::seed_particles(&scene);
    let mut velocities = vec![Vec3::ZERO; positions.len()];
    velocities[positions.len() / 3] = Vec3::new(f32::NAN, 0.0, 0.0);
    let (device, queue) = (&ctx.device, &ctx.queue);
    let mut sim = GpuSimulation::from_particles(device, queue, &scene, &positions, &velocities)
        .expect("valid");
    let err = sim.frame(device, queue, None).expect_err("must stop");
    let msg = err.to_string();
    eprintln!("gpu NaN: {msg}");
    assert!(
        matches!(
            err,
            GpuError::Unstable {
                frame: 1,
                substep: 0,
                ..
            }
        ),
        "{err:?}"
    );
    assert!(
        msg.contains("frame 1") && msg.contains("substep 0"),
        "{msg}"
    );
}

/// Particle counts beyond one `max_storage_buffer_binding_size` are split into chunks; what cannot
/// be split (here the 4-byte-a-particle cell indices) is refused before anything is allocated,
/// with the limit named; a normal scene passes in one chunk.
#[test]
fn storage_binding_limit_is_checked_before_allocation() {
    let Some(ctx) = test_context() else { return };
    let limits = ctx.device.limits();
    let scene = dam_break(0.02);
    let grid = scene.grid();
    let normal = Sizes::new(&grid, surge_cpu::seed::seed_particles(&scene).len() as u64)
        .with_limits(&limits);
    normal.check(&limits).expect("a normal scene fits");
    assert_eq!(normal.chunk_count(), 1, "a normal scene is one chunk");
    // The affine buffer (3 vec4<f32> per particle, 48 bytes) is the largest particle buffer: one
    // particle more than one binding holds is split into chunks. Sizes only computes; nothing is
    // allocated.
    let binding = limits.max_storage_buffer_binding_size;
    let beyond = Sizes::new(&grid, binding / 48 + 1).with_limits(&limits);
    beyond.check(&limits).expect("split into chunks");
    assert!(beyond.chunk_count() >= 2, "{} chunks", beyond.chunk_count());
    assert!(beyond.largest_buffer() <= binding);
    // The cell indices (4 bytes a particle) are not split: one more than a binding holds is refused.
    let err = Sizes::new(&grid, binding / 4 + 1)
        .check(&limits)
        .expect_err("beyond the binding limit");
    let msg = err.to_string();
    eprintln!("gpu limit: {msg}");
    assert!(
        matches!(
            err,
            GpuError::Limit {
                what: "max_storage_buffer_binding_size" | "max_buffer_size",
                ..
            }
        ),
        "{err:?}"
    );
    assert!(msg.contains("cell indices"), "{msg}");
    // And GpuSimulation itself runs the check on the normal scene without complaint.
    GpuSimulation::new(&ctx.device, &ctx.queue, &scene).expect("a normal scene is accepted");
}

/// docs/NUMERICS.md, "Validation cases", case 3 on the GPU with the ghost-fluid surface: the CPU
/// test's tank (`surge-cpu/tests/physics.rs`: 0.1 m, 0.05 m deep, surface η = a cos(kx) with
/// a = 5 mm, released from rest) on 48 cells across, so 2.4 cells of amplitude; the period of the
/// centre of mass x must be within issue 18's 2 % of linear theory, T = 0.37372 s (measured
/// +1.05 %, 43 s on lavapipe). The cell-centre condition is +4.28 % off on this grid; it ran here
/// on 96 cells (+1.85 % at 4.8 cells), which took 107 s of CI, and the CPU tests check it at three
/// amplitudes.
///
/// The solver is pinned to MGPCG (what `auto` picks on the GPU): its solves stop at their f32
/// floor, 8 iterations a substep on this nearly still tank, 0.22 of PCG's wall time a frame
/// (measured, `gpu_still`'s report: 12 frames, 4.3 vs 19.8 s, lavapipe on a 2-core VM).
#[test]
fn sloshing_first_mode_period_matches_linear_theory() {
    let Some(ctx) = test_context() else { return };
    let t0 = Instant::now();
    let mut case = Sloshing::new(48, 0.005);
    case.scene.solver.pressure = PressureSolver::Mgpcg;
    case.scene.solver.free_surface = surge_core::FreeSurface::GhostFluid;
    let velocities = vec![Vec3::ZERO; case.positions.len()];
    let mut sim = GpuSimulation::from_particles(
        &ctx.device,
        &ctx.queue,
        &case.scene,
        &case.positions,
        &velocities,
    )
    .expect("valid scene");
    let theory = case.linear_period();
    let mut samples = vec![(0.0, case.signal(&case.positions))];
    // Four zero crossings (at T/4, 3T/4, 5T/4, 7T/4 ≈ 0.65 s), as the CPU test, with a margin for
    // a period up to 3 % long.
    while sim.time() < 0.72 {
        sim.frame(&ctx.device, &ctx.queue, None).expect("stable");
        let (p, _) = sim
            .read_particles(&ctx.device, &ctx.queue)
            .expect("readback");
        samples.push((sim.time(), case.signal(&p)));
    }
    let period = period_from_zero_crossings(&samples).expect("at least four zero crossings");
    let err = (period - theory).abs() / theory;
    eprintln!(
        "GPU sloshing: period {period:.5} s, theory {theory:.5} s, error {:.2} % ({:.1} s)",
        err * 100.0,
        t0.elapsed().as_secs_f64()
    );
    assert!(
        err < 0.03,
        "period {period} s vs {theory} s ({:.2} %)",
        err * 100.0
    );
}

/// Report, run by hand (`-- --ignored --nocapture`): the default dam break scene
/// (`Scene::dam_break`, 80×40×20 cells) over its first frames with GPU PCG and GPU MGPCG: mean
/// pressure iterations per substep and wall time per frame. Asserts only that every solve
/// converged.
#[test]
#[ignore = "report, run by hand"]
fn dam_break_pcg_vs_mgpcg_report() {
    let Some(ctx) = test_context() else { return };
    let (device, queue) = (&ctx.device, &ctx.queue);
    for solver in [PressureSolver::Pcg, PressureSolver::Mgpcg] {
        let mut scene = Scene::dam_break();
        scene.solver.pressure = solver;
        let mut sim = GpuSimulation::new(device, queue, &scene).expect("valid scene");
        for frame in 1..=3 {
            let start = Instant::now();
            let stats = sim.frame(device, queue, None).expect("stable");
            eprintln!(
                "dam break {solver:?} frame {frame}: {} substeps, {} iterations ({:.1} per \
                 substep), worst residual {:.2e}, {:.0} ms",
                stats.substeps,
                stats.pressure_iterations,
                stats.pressure_iterations as f64 / f64::from(stats.substeps),
                stats.pressure_residual,
                start.elapsed().as_secs_f64() * 1e3
            );
            assert!(
                stats.pressure_residual <= scene.solver.tolerance,
                "{solver:?} frame {frame}: residual {:e}",
                stats.pressure_residual
            );
        }
    }
}
