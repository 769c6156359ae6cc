//! The volume correction (`physics.volume_correction`) on the GPU against its CPU twin
//! (`surge_cpu::volume`): a coarse collapsing column keeps its volume with the correction on, as
//! the CPU's does, and a state with nothing to correct comes out bit for bit as with the
//! correction off.
//!
//! Run: `cargo test --release -p surge-gpu --test gpu_volume -- --nocapture` (lavapipe when no GPU
//! is present).

use std::time::Instant;

use glam::Vec3;
use surge_core::Scene;
use surge_core::reference::tank;
use surge_cpu::CpuSimulation;
use surge_gpu::GpuSimulation;
use surge_gpu::testing::test_context;

/// Liquid volume from the particles, m³: Σ over cells of min(1, n / ppc)·Δx³ (the measure of
/// `surge-cpu/tests/soak.rs`).
fn particle_volume(scene: &Scene, positions: &[Vec3]) -> f64 {
    let g = scene.grid();
    let ppc = f64::from(scene.solver.particles_per_cell);
    let mut counts = vec![0u32; g.cell_count()];
    for x in positions {
        counts[surge_cpu::bin::cell_of(&g, *x)] += 1;
    }
    let cell = f64::from(g.dx).powi(3);
    counts
        .iter()
        .map(|&n| (f64::from(n) / ppc).min(1.0) * cell)
        .sum()
}

/// A 16×12×2-cell tank of 1 cm cells with a 4×9×2-cell column collapsing into it, 50 fps.
fn column(kappa: f64) -> Scene {
    let mut scene = tank([0.16, 0.12, 0.02], 0.01, [0.04, 0.09, 0.02]);
    scene.time.fps = 50.0;
    scene.physics.volume_correction = kappa;
    scene
}

/// Volume drift (fraction) of the CPU and the GPU run of `scene` after `frames` frames.
fn drifts(ctx: &surge_gpu::GpuContext, scene: &Scene, frames: u32) -> (f64, f64) {
    let mut cpu = CpuSimulation::new(scene).expect("valid scene");
    let mut gpu = GpuSimulation::new(&ctx.device, &ctx.queue, scene).expect("valid scene");
    let v0 = particle_volume(scene, cpu.positions());
    for _ in 0..frames {
        cpu.advance_frame().expect("stable");
        gpu.frame(&ctx.device, &ctx.queue, None).expect("stable");
    }
    let (p, _) = gpu
        .read_particles(&ctx.device, &ctx.queue)
        .expect("readback");
    (
        particle_volume(scene, cpu.positions()) / v0 - 1.0,
        particle_volume(scene, &p) / v0 - 1.0,
    )
}

#[test]
fn corrected_column_keeps_its_volume_on_gpu_as_on_cpu() {
    let Some(ctx) = test_context() else { return };
    let start = Instant::now();
    // 2 s simulated: the column collapses, splashes against the far wall and sloshes.
    let frames = 100;
    let (cpu_off, gpu_off) = drifts(&ctx, &column(0.0), frames);
    let (cpu_on, gpu_on) = drifts(&ctx, &column(0.5), frames);
    eprintln!(
        "column 2 s: volume drift off CPU {:+.2} % GPU {:+.2} %, κ = 0.5 CPU {:+.2} % GPU {:+.2} % ({:.1} s)",
        cpu_off * 100.0,
        gpu_off * 100.0,
        cpu_on * 100.0,
        gpu_on * 100.0,
        start.elapsed().as_secs_f64()
    );
    // Uncorrected, the coarse column loses volume on both backends; corrected, neither does.
    assert!(cpu_off < -0.01 && gpu_off < -0.01, "{cpu_off} {gpu_off}");
    assert!(cpu_on.abs() < 0.01, "CPU corrected drift {cpu_on}");
    assert!(gpu_on.abs() < 0.01, "GPU corrected drift {gpu_on}");
    // The backends' runs part ways (f32 against f64 solves, a chaotic splash), so they agree on
    // the figure, not on particles: within 1 % of the volume.
    assert!(
        (gpu_on - cpu_on).abs() < 0.01,
        "GPU {gpu_on} vs CPU {cpu_on}"
    );
}

/// A tank at rest holds exactly `particles_per_cell` in every cell: the correction solves a zero
/// right-hand side and must move nothing and leave the substep's pressure and report as they
/// were, so the run is bit-identical to the run with the correction off.
#[test]
fn correction_with_nothing_to_correct_is_bit_identical_to_off() {
    let Some(ctx) = test_context() else { return };
    let start = Instant::now();
    let run = |kappa: f64| {
        let mut scene = tank([0.08, 0.08, 0.02], 0.01, [0.08, 0.04, 0.02]);
        scene.time.fps = 30.0;
        scene.solver.max_iterations = 100;
        scene.physics.volume_correction = kappa;
        let mut sim = GpuSimulation::new(&ctx.device, &ctx.queue, &scene).expect("valid");
        let stats: Vec<_> = (0..10)
            .map(|_| {
                let s = sim.frame(&ctx.device, &ctx.queue, None).expect("stable");
                (
                    s.substeps,
                    s.pressure_iterations,
                    s.pressure_residual.to_bits(),
                    s.max_divergence.to_bits(),
                    s.max_speed.to_bits(),
                )
            })
            .collect();
        let (p, v) = sim.read_particles(&ctx.device, &ctx.queue).expect("read");
        let pressure: Vec<f32> = surge_gpu::testing::read(
            &ctx.device,
            &ctx.queue,
            &sim.field().pressure,
            sim.grid().cell_count(),
        )
        .expect("read");
        let bits = |v: &[Vec3]| -> Vec<u32> {
            v.iter()
                .flat_map(|x| x.to_array().map(f32::to_bits))
                .collect()
        };
        let pressure: Vec<u32> = pressure.iter().map(|p| p.to_bits()).collect();
        (stats, bits(&p), bits(&v), pressure)
    };
    let off = run(0.0);
    let on = run(0.5);
    assert!(off.0 == on.0, "frame statistics differ");
    assert!(off.1 == on.1, "positions differ");
    assert!(off.2 == on.2, "velocities differ");
    assert!(off.3 == on.3, "pressure differs");
    eprintln!(
        "rest tank: correction on and off bit-identical over 10 frames ({:.1} s)",
        start.elapsed().as_secs_f64()
    );
}
