//! Control from code between frames. Single substeps off the frame clock
//! (`GpuSimulation::step_by`, twin `CpuSimulation::step`): a faucet over a pool stepped by hand
//! then run to the end of the frame agrees with the CPU stepped alike, and lands on the frame's
//! time. Particles added from code (`GpuSimulation::add_particles`, twin
//! `CpuSimulation::add_particles`): a block of liquid dropped into the air above a pool falls
//! freely (its mean velocity is the ballistic one) on both backends, the two backends agree
//! particle by particle, an obstacle moved from code keeps its motion across the addition on the
//! GPU (which rebuilds its buffers to add), and bad particles get the typed error on both.
//!
//! Run: `cargo test --release -p surge-gpu --test gpu_control`.

use glam::Vec3;
use surge_core::emitter::{Emitter, Region};
use surge_core::{FluidBox, Obstacle, ObstacleShape, Scene, Transfer};
use surge_cpu::{CpuError, CpuSimulation};
use surge_gpu::testing::test_context;
use surge_gpu::{GpuError, GpuSimulation};

/// A 0.16 × 0.12 × 0.06 m tank of 1 cm cells at 30 fps with a 3 cm layer of water.
fn pool(transfer: Transfer) -> Scene {
    let mut s = Scene::dam_break();
    s.domain.size = [0.16, 0.12, 0.06];
    s.domain.cell_size = 0.01;
    s.time.fps = 30.0;
    s.time.frames = 3;
    s.solver.transfer = transfer;
    s.fluid = vec![FluidBox {
        min: [0.0; 3],
        max: [0.16, 0.03, 0.06],
    }];
    s
}

/// A 2 cm cube of particles, 8 a cell as the seeding puts them (two per cell along each axis, at
/// the quarter points), with its low corner at `min`, all moving at `velocity`.
fn block(min: Vec3, velocity: Vec3) -> (Vec<Vec3>, Vec<Vec3>) {
    let h = 0.005;
    let mut x = Vec::new();
    for k in 0..4 {
        for j in 0..4 {
            for i in 0..4 {
                let c = Vec3::new(i as f32, j as f32, k as f32) * h + Vec3::splat(h / 2.0);
                x.push(min + c);
            }
        }
    }
    let v = vec![velocity; x.len()];
    (x, v)
}

fn mean(v: &[Vec3]) -> Vec3 {
    v.iter().copied().sum::<Vec3>() / v.len() as f32
}

/// The block let go 4 cm above the pool with a sideways speed: two frames later (1/15 s, before
/// it reaches the water) its mean velocity is the ballistic (0.2, −g·t, 0) m/s within 1 %
/// and 1 mm/s, and its centre has fallen what the substeps' explicit update predicts within 2 %, on both backends; the counts agree and
/// particle i of the GPU is particle i of the CPU within a tenth of a cell (FLIP and APIC).
#[test]
fn a_dropped_block_falls_freely_and_the_backends_agree() {
    let Some(ctx) = test_context() else { return };
    let (device, queue) = (&ctx.device, &ctx.queue);
    for transfer in [Transfer::Flip, Transfer::Apic] {
        let s = pool(transfer);
        let mut gpu = GpuSimulation::new(device, queue, &s).expect("valid scene");
        let mut cpu = CpuSimulation::new(&s).expect("valid scene");
        gpu.frame(device, queue, None).expect("GPU stable");
        cpu.advance_frame().expect("CPU stable");
        let before = cpu.positions().len();
        assert_eq!(gpu.particle_count() as usize, before);
        let (x, v) = block(Vec3::new(0.03, 0.07, 0.02), Vec3::new(0.2, 0.0, 0.0));
        let added = x.len();
        gpu.add_particles(device, queue, x.clone(), v.clone())
            .expect("GPU adds");
        cpu.add_particles(x.clone(), v.clone()).expect("CPU adds");
        assert_eq!(gpu.particle_count() as usize, before + added);
        assert_eq!(cpu.positions().len(), before + added);
        // Appended after the others, as given (they lie inside the domain).
        let (gx, _) = gpu.read_particles(device, queue).expect("readback");
        assert_eq!(&gx[before..], x.as_slice());
        assert_eq!(&cpu.positions()[before..], x.as_slice());
        let y0 = mean(&x).y;
        // The substeps' time steps, for the drop the step's order predicts.
        let mut steps = Vec::new();
        for frame in 2..=3 {
            let g = gpu.frame(device, queue, None).expect("GPU stable");
            let c = cpu.advance_frame().expect("CPU stable");
            assert_eq!(g.substeps, c.substeps, "{transfer:?} frame {frame}");
            assert_eq!(g.particles, (before + added) as u64);
            assert_eq!(c.particles, (before + added) as u64);
            let dt = 1.0 / s.time.fps / f64::from(g.substeps);
            steps.extend(std::iter::repeat_n(dt, g.substeps as usize));
        }
        let t = 2.0 / s.time.fps as f32;
        let g = 9.81f32;
        // Each substep moves the particles with the velocity the previous one ended with, before
        // this one's gravity (advection comes first): the drop is Σ_k Δt_k·g·Σ_{j<k} Δt_j, the
        // ballistic g·t²/2 less one substep's share (about 10 % here, first order in Δt).
        let mut fall = 0.0;
        let mut elapsed = 0.0;
        for dt in &steps {
            fall += dt * f64::from(g) * elapsed;
            elapsed += dt;
        }
        let fall = fall as f32;
        let (gx, gv) = gpu.read_particles(device, queue).expect("readback");
        let backends = [
            ("GPU", &gx[before..], &gv[before..]),
            (
                "CPU",
                &cpu.positions()[before..],
                &cpu.velocities()[before..],
            ),
        ];
        for (name, x, v) in backends {
            let (vm, drop) = (mean(v), y0 - mean(x).y);
            eprintln!(
                "{transfer:?} {name}: mean velocity {vm} m/s (ballistic (0.2, {:.4}, 0)), fell {drop:.5} m (the step's order predicts {fall:.5}; g·t²/2 = {:.5})",
                -g * t,
                0.5 * g * t * t
            );
            assert!(
                (vm.y + g * t).abs() <= 0.01 * g * t,
                "{transfer:?} {name}: vy {}",
                vm.y
            );
            assert!(
                (vm.x - 0.2).abs() <= 0.01 * 0.2 && vm.z.abs() <= 1e-3,
                "{transfer:?} {name}: {vm}"
            );
            assert!(
                (drop / fall - 1.0).abs() <= 0.02,
                "{transfer:?} {name}: fell {drop} m"
            );
        }
        let worst = gx
            .iter()
            .zip(cpu.positions())
            .map(|(a, b)| (*a - *b).abs().max_element())
            .fold(0.0f32, f32::max);
        eprintln!("{transfer:?}: worst |x_gpu − x_cpu| {worst:.2e} m");
        assert!(worst < 0.1 * s.domain.cell_size as f32, "{worst} m");
    }
}

/// The GPU adds by continuing on new buffers, so what it keeps outside the particle state must
/// come along: a sphere moved from code, then particles added, gives the same bits as the
/// particles added first and the sphere moved after, over the next two frames.
#[test]
fn an_obstacle_moved_from_code_keeps_its_motion_across_an_addition() {
    let Some(ctx) = test_context() else { return };
    let (device, queue) = (&ctx.device, &ctx.queue);
    let mut s = pool(Transfer::Flip);
    s.obstacles = vec![Obstacle {
        shape: ObstacleShape::Sphere { radius: 0.015 },
        center: [0.11, 0.05, 0.03],
        rotation: [0.0; 3],
        keyframes: vec![],
    }];
    let (x, v) = block(Vec3::new(0.03, 0.07, 0.02), Vec3::ZERO);
    let target = [0.11, 0.035, 0.03];
    let run = |move_first: bool| {
        let mut gpu = GpuSimulation::new(device, queue, &s).expect("valid scene");
        gpu.frame(device, queue, None).expect("stable");
        if move_first {
            gpu.move_obstacle(device, 0, target, [0.0; 3])
                .expect("moves");
            gpu.add_particles(device, queue, x.clone(), v.clone())
                .expect("adds");
        } else {
            gpu.add_particles(device, queue, x.clone(), v.clone())
                .expect("adds");
            gpu.move_obstacle(device, 0, target, [0.0; 3])
                .expect("moves");
        }
        for _ in 0..2 {
            let f = gpu.frame(device, queue, None).expect("stable");
            assert_eq!(f.particles_in_solid, 0);
        }
        let (x, v) = gpu.read_particles(device, queue).expect("readback");
        x.iter()
            .chain(&v)
            .flat_map(|p| p.to_array().map(f32::to_bits))
            .collect::<Vec<u32>>()
    };
    let moved_then_added = run(true);
    assert!(
        moved_then_added == run(false),
        "the motion set before the addition was lost"
    );
    // The sphere did move: a run that never moves it differs.
    let mut still = GpuSimulation::new(device, queue, &s).expect("valid scene");
    still.frame(device, queue, None).expect("stable");
    still
        .add_particles(device, queue, x.clone(), v.clone())
        .expect("adds");
    for _ in 0..2 {
        still.frame(device, queue, None).expect("stable");
    }
    let (sx, _) = still.read_particles(device, queue).expect("readback");
    let n = sx.len();
    let moved: Vec<f32> = moved_then_added[..3 * n]
        .iter()
        .map(|&b| f32::from_bits(b))
        .collect();
    let differ = sx
        .iter()
        .zip(moved.chunks_exact(3))
        .map(|(a, b)| (*a - Vec3::new(b[0], b[1], b[2])).length())
        .fold(0.0f32, f32::max);
    assert!(
        differ > 1e-3,
        "the moved sphere changed nothing ({differ} m)"
    );
}

/// Bad particles get the typed error on both backends, with the same message, and change nothing.
#[test]
fn bad_particles_are_refused_alike() {
    let Some(ctx) = test_context() else { return };
    let (device, queue) = (&ctx.device, &ctx.queue);
    let mut s = pool(Transfer::Flip);
    let seeded = CpuSimulation::new(&s).expect("valid").positions().len() as u64;
    s.solver.max_particles = Some(seeded + 10);
    let mut gpu = GpuSimulation::new(device, queue, &s).expect("valid scene");
    let mut cpu = CpuSimulation::new(&s).expect("valid scene");
    let (x, v) = block(Vec3::new(0.03, 0.07, 0.02), Vec3::ZERO);
    let cases = [
        (
            x[..3].to_vec(),
            v[..2].to_vec(),
            "3 positions but 2 velocities",
        ),
        (
            vec![Vec3::new(0.05, f32::NAN, 0.02)],
            vec![Vec3::ZERO],
            "position 0 is",
        ),
        (x.clone(), v.clone(), "solver.max_particles = "),
    ];
    for (x, v, want) in cases {
        let c = cpu
            .add_particles(x.clone(), v.clone())
            .expect_err("refused");
        let g = gpu.add_particles(device, queue, x, v).expect_err("refused");
        assert!(matches!(c, CpuError::InvalidParticles(_)), "{c}");
        assert!(matches!(g, GpuError::InvalidParticles(_)), "{g}");
        assert_eq!(c.to_string(), g.to_string());
        assert!(c.to_string().contains(want), "{c}");
    }
    assert_eq!(cpu.positions().len() as u64, seeded);
    assert_eq!(u64::from(gpu.particle_count()), seeded);
    // Ten fit the declared capacity exactly.
    cpu.add_particles(x[..10].to_vec(), v[..10].to_vec())
        .expect("fits");
    gpu.add_particles(device, queue, x[..10].to_vec(), v[..10].to_vec())
        .expect("fits");
    assert_eq!(u64::from(gpu.particle_count()), seeded + 10);
    cpu.advance_frame().expect("stable");
    gpu.frame(device, queue, None).expect("stable");
}

/// Three substeps of 4 ms by hand, then the rest of the frame, with a faucet pouring into the
/// pool (its batches follow the substeps' times): the GPU's counts equal the CPU's after every
/// step, its particles are the CPU's within a tenth of a cell, both clocks read 12 ms and then
/// exactly 1/30 s, and the frame index moves only with the frame. A dt that is not a positive
/// number is refused.
#[test]
fn substeps_off_the_frame_clock_agree_with_the_cpu() {
    let Some(ctx) = test_context() else { return };
    let (device, queue) = (&ctx.device, &ctx.queue);
    let mut s = pool(Transfer::Flip);
    s.emitter.push(Emitter {
        region: Region::Box {
            min: [0.02, 0.08, 0.02],
            max: [0.04, 0.10, 0.04],
        },
        velocity: [0.2, -1.0, 0.0],
        start: 0.0,
        stop: None,
    });
    let mut gpu = GpuSimulation::new(device, queue, &s).expect("valid scene");
    let mut cpu = CpuSimulation::new(&s).expect("valid scene");
    assert!(matches!(
        gpu.step_by(device, queue, 0.0),
        Err(GpuError::InvalidScene(_))
    ));
    let close = |gpu: &GpuSimulation, cpu: &CpuSimulation, what: &str| {
        let (x, _) = gpu.read_particles(device, queue).expect("readback");
        assert_eq!(x.len(), cpu.positions().len(), "{what}: counts");
        let worst = x
            .iter()
            .zip(cpu.positions())
            .map(|(a, b)| (*a - *b).abs().max_element())
            .fold(0.0f32, f32::max);
        eprintln!(
            "{what}: {} particles, worst |x_gpu − x_cpu| {worst:.2e} m",
            x.len()
        );
        assert!(worst < 0.1 * s.domain.cell_size as f32, "{what}: {worst} m");
    };
    let mut emitted = 0;
    for k in 1..=3 {
        let g = gpu.step_by(device, queue, 0.004).expect("GPU stable");
        let c = cpu.step(0.004).expect("CPU stable");
        assert_eq!(g.particles_emitted, c.particles_emitted, "step {k}");
        assert_eq!((g.frame, g.substeps), (0, 1), "step {k}");
        emitted += g.particles_emitted;
        assert_eq!(gpu.time(), cpu.time());
        assert_eq!(gpu.frame_index(), 0);
        close(&gpu, &cpu, &format!("step {k}"));
    }
    assert!(emitted > 0, "the faucet poured nothing in 12 ms");
    assert!((gpu.time() - 0.012).abs() < 1e-12, "{}", gpu.time());
    let g = gpu.frame(device, queue, None).expect("GPU stable");
    let c = cpu.advance_frame().expect("CPU stable");
    assert_eq!((g.frame, g.substeps), (c.frame, c.substeps));
    assert_eq!(g.particles, c.particles);
    assert_eq!(gpu.time(), 1.0 / 30.0);
    assert_eq!(cpu.time(), 1.0 / 30.0);
    close(&gpu, &cpu, "the rest of frame 1");
}
