//! The volume correction (`physics.volume_correction`) on the GPU against its CPU twin
//! (`surge_cpu::volume`): a coarse collapsing column comes out with the same particle-count volume
//! as on the CPU, one substep's displacement around under-dense interior cells matches the CPU's,
//! and a state with nothing to correct comes out bit for bit as with the correction off.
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
    // Jittered throughout, as the liquid of a long run is: in this column nearly every particle
    // is in the surface band that seeding leaves on the lattice (`surge_core::seed`), and a
    // lattice sloshes as one, so the figures below would be those of an unusually regular liquid.
    scene.solver.jitter_surface = true;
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
fn corrected_column_volume_on_gpu_as_on_cpu() {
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
    // The particle count reads less than the liquid holds once FLIP disorders it (docs/NUMERICS.md,
    // "Volume correction"): measured −7.6 % CPU, −7.3 % GPU uncorrected. The signed correction
    // evens the cells out beyond its dead band and does not spread the liquid to fill the count
    // (the one-sided one of before did, and read 0): −5.2 % and −5.4 %.
    assert!(cpu_off < -0.05 && gpu_off < -0.05, "{cpu_off} {gpu_off}");
    assert!(
        cpu_on > cpu_off + 0.01,
        "CPU corrected drift {cpu_on}, off {cpu_off}"
    );
    assert!(
        gpu_on > gpu_off + 0.01,
        "GPU corrected drift {gpu_on}, off {gpu_off}"
    );
    assert!(cpu_on < -0.02 && gpu_on < -0.02, "{cpu_on} {gpu_on}");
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

/// The correction's displacement of one substep, on both backends, of a still tank of 1 cm cells
/// (16×8×4, liquid 6 cells deep, 2×2×2 particles per cell at the sub-cell centres) with two
/// interior cells thinned to 4 and 1 particle of 8 (e = −2/8, and −5/8 clamped to −MAX_DEFICIT
/// past the dead band), a surface cell (under the air) thinned to 4, and an interior cell packed
/// with 8 more: the
/// positions after one step with κ = 0.5 less those after the same step with κ = 0, particle by
/// particle. The step before the correction is the same in both runs of a backend, so the
/// difference is the correction's own displacement.
#[test]
fn under_dense_interior_cells_draw_particles_in_on_gpu_as_on_cpu() {
    let Some(ctx) = test_context() else { return };
    let start = Instant::now();
    let dx = 0.01f32;
    let (nx, ny, nz, depth) = (16usize, 8usize, 4usize, 6usize);
    let mut scene = tank([0.16, 0.08, 0.04], f64::from(dx), [0.16, 0.06, 0.04]);
    scene.solver.particles_per_cell = 8;
    let cell = |i: usize, j: usize, k: usize| i + nx * (j + ny * k);
    let (hole, empty, thin, packed) = (cell(4, 2, 1), cell(11, 2, 2), cell(8, 5, 1), cell(7, 1, 2));
    let mut positions = Vec::new();
    for k in 0..nz {
        for j in 0..depth {
            for i in 0..nx {
                let c = cell(i, j, k);
                let keep = match c {
                    _ if c == hole || c == thin => 4,
                    _ if c == empty => 1,
                    _ => 8,
                };
                for s in 0..keep {
                    let sub = |b: usize| 0.25 + 0.5 * ((s >> b) & 1) as f32;
                    let base = Vec3::new(i as f32, j as f32, k as f32);
                    positions.push((base + Vec3::new(sub(0), sub(1), sub(2))) * dx);
                    if c == packed {
                        positions
                            .push((base + Vec3::new(sub(1), sub(2), sub(0)) * 0.9 + 0.05) * dx);
                    }
                }
            }
        }
    }
    let v = vec![Vec3::ZERO; positions.len()];
    let dt = 1e-3;
    let step = |kappa: f64| {
        let mut scene = scene.clone();
        scene.physics.volume_correction = kappa;
        let mut cpu = CpuSimulation::from_particles(&scene, positions.clone(), v.clone())
            .expect("valid scene");
        cpu.step(dt).expect("stable");
        let mut gpu =
            GpuSimulation::from_particles(&ctx.device, &ctx.queue, &scene, &positions, &v)
                .expect("valid scene");
        gpu.step_by(&ctx.device, &ctx.queue, dt).expect("stable");
        let (p, _) = gpu
            .read_particles(&ctx.device, &ctx.queue)
            .expect("readback");
        (cpu.positions().to_vec(), p)
    };
    let (cpu_off, gpu_off) = step(0.0);
    let (cpu_on, gpu_on) = step(0.5);
    let shift = |on: &[Vec3], off: &[Vec3]| -> Vec<Vec3> {
        on.iter().zip(off).map(|(a, b)| *a - *b).collect()
    };
    let (cpu, gpu) = (shift(&cpu_on, &cpu_off), shift(&gpu_on, &gpu_off));
    let largest = cpu.iter().map(|d| d.length()).fold(0.0f32, f32::max);
    let apart = cpu
        .iter()
        .zip(&gpu)
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0f32, f32::max);
    // Into a hole: the mean displacement of the particles of the six neighbours of `c`, towards
    // the centre of `c`, metres.
    let inwards = |d: &[Vec3], c: usize| -> f32 {
        let centre = Vec3::new(
            (c % nx) as f32,
            ((c / nx) % ny) as f32,
            (c / (nx * ny)) as f32,
        ) * dx
            + Vec3::splat(0.5 * dx);
        let (mut sum, mut n) = (0.0, 0);
        for (x, d) in positions.iter().zip(d) {
            let r = centre - *x;
            if r.abs().max_element() < 1.5 * dx && r.abs().min_element() < 0.5 * dx {
                let far = r.abs().cmpgt(Vec3::splat(0.5 * dx));
                if far.bitmask().count_ones() == 1 {
                    sum += d.dot(r.normalize());
                    n += 1;
                }
            }
        }
        sum / n as f32
    };
    // The thinned surface cell's own particles: its excess is 0, so nothing draws them down.
    let surface = |d: &[Vec3]| -> f32 {
        let lo = Vec3::new(8.0, 5.0, 1.0) * dx;
        positions
            .iter()
            .zip(d)
            .filter(|(x, _)| {
                (**x - lo).cmpge(Vec3::ZERO).all() && (**x - lo).cmplt(Vec3::splat(dx)).all()
            })
            .map(|(_, d)| d.y)
            .fold(0.0f32, |a, b| a.min(b))
    };
    eprintln!(
        "under-dense cells, one substep κ = 0.5: largest CPU shift {:.3e} m, GPU − CPU up to {apart:.3e} m; \
         into the holes CPU {:.3e} / {:.3e} m, GPU {:.3e} / {:.3e} m; surface cell lowest dy CPU {:.3e} GPU {:.3e} ({:.1} s)",
        largest,
        inwards(&cpu, hole),
        inwards(&cpu, empty),
        inwards(&gpu, hole),
        inwards(&gpu, empty),
        surface(&cpu),
        surface(&gpu),
        start.elapsed().as_secs_f64()
    );
    assert!(
        largest > 0.05 * dx,
        "the correction moved little: {largest}"
    );
    for d in [&cpu, &gpu] {
        assert!(inwards(d, hole) > 0.01 * dx && inwards(d, empty) > 0.01 * dx);
    }
    // The cells mirror each other; past the dead band the half-empty one has e = −2/8 and the
    // nearly empty one −5/8, clamped to −MAX_DEFICIT = −4/8: it draws twice as hard (2.5 times
    // unclamped), on both backends.
    for d in [&cpu, &gpu] {
        let ratio = inwards(d, empty) / inwards(d, hole);
        assert!(
            (ratio - 2.0).abs() < 0.2,
            "nearly empty against half-empty: {ratio}"
        );
    }
    // Nothing pulls the thinned surface cell's particles down (a pull as the hole's would move
    // them some 1e-4 m).
    for d in [&cpu, &gpu] {
        assert!(
            surface(d) > -0.1 * inwards(d, hole),
            "surface cell pulled in: {}",
            surface(d)
        );
    }
    // The CPU solves to a relative residual of 1e-2 (`surge_cpu::volume::SOLVE_TOLERANCE`), the
    // GPU to the scene's 1e-5: measured 1.4 % of the largest shift apart.
    assert!(
        apart < 0.03 * largest,
        "GPU and CPU displacements differ by {apart}"
    );
}
