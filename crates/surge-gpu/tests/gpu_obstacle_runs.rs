//! Whole runs with obstacles on the GPU backend, the CPU tests' scenes on small grids:
//! a fast dam break against a one-cell wall and a fast paddle leave no particle inside a solid or
//! beyond it (checked at every frame with surge-core's exact distance, independently of the
//! GPU's own count), a pool around a sphere stays at rest, and a short run with a rotated box and
//! a moving sphere agrees with the CPU backend.

use glam::Vec3;
use surge_core::reference::tank;
use surge_core::{Keyframe, Obstacle, ObstacleSet, ObstacleShape, PressureSolver, Scene};
use surge_cpu::CpuSimulation;
use surge_gpu::GpuSimulation;
use surge_gpu::testing::{test_context, test_context_with_buffer_limits};

/// Particles inside an obstacle (φ < 0 at time `t`) or outside the domain.
fn violations(scene: &Scene, positions: &[Vec3], t: f64) -> usize {
    let set = ObstacleSet::new(&scene.obstacles, scene.domain.cell_size);
    let st = set.state(t, t);
    let ext = Vec3::from(scene.grid().extent());
    positions
        .iter()
        .filter(|&&x| st.phi(x) < 0.0 || x.cmplt(Vec3::ZERO).any() || x.cmpgt(ext).any())
        .count()
}

fn boxed(center: [f64; 3], size: [f64; 3]) -> Obstacle {
    Obstacle {
        shape: ObstacleShape::Box { size },
        center,
        rotation: [0.0; 3],
        keyframes: vec![],
    }
}

/// A liquid block thrown at 4 m/s against a wall one cell thick with CFL 3 (three cells per
/// substep: enough to jump the wall without the path check): after every frame no particle is in
/// the wall or beyond it, the GPU counted none, and the liquid did reach the wall.
#[test]
fn fast_dam_break_never_crosses_a_one_cell_wall_on_the_gpu() {
    let Some(ctx) = test_context() else { return };
    let (device, queue) = (&ctx.device, &ctx.queue);
    let dx = 1.0 / 64.0;
    let mut scene = tank([0.375, 0.25, 0.0625], dx, [0.2, 0.2, 0.0625]);
    scene.time.cfl = 3.0;
    let wall_lo = 20.0 * dx;
    scene.obstacles = vec![boxed([wall_lo + 0.5 * dx, 0.125, 0.03125], [dx, 0.5, 0.2])];
    let positions = surge_cpu::seed::seed_particles(&scene);
    let velocities = vec![Vec3::new(4.0, 0.0, 0.0); positions.len()];
    let n0 = positions.len();
    let mut sim =
        GpuSimulation::from_particles(device, queue, &scene, &positions, &velocities).expect("ok");
    let mut reached = 0.0f32;
    for frame in 1..=3 {
        let s = sim.frame(device, queue, None).expect("stable");
        let (x, _) = sim.read_particles(device, queue).expect("readback");
        let bad = violations(&scene, &x, sim.time());
        let past = x.iter().filter(|p| p.x >= wall_lo as f32).count();
        assert_eq!(
            (bad, past, s.particles_in_solid),
            (0, 0, 0),
            "frame {frame}: in solid, past the wall, reported"
        );
        assert_eq!(x.len(), n0);
        reached = reached.max(x.iter().map(|p| p.x).fold(0.0, f32::max));
    }
    assert!(
        reached > (wall_lo - 0.5 * dx) as f32,
        "front at {reached}, wall at {wall_lo}"
    );
}

/// A paddle two cells thick sweeps through a pool at 3 m/s: no particle is inside it after any
/// frame, the solid speed enters the substep plan, and the liquid ahead is pushed along.
#[test]
fn fast_paddle_never_holds_a_particle_on_the_gpu() {
    let Some(ctx) = test_context() else { return };
    let (device, queue) = (&ctx.device, &ctx.queue);
    let dx = 1.0 / 32.0;
    let mut scene = tank([0.5, 0.25, 0.0625], dx, [0.5, 0.1, 0.0625]);
    scene.time.fps = 60.0;
    let mut paddle = boxed([0.1, 0.1, 0.03125], [2.0 * dx, 0.14, 0.2]);
    paddle.keyframes = vec![
        Keyframe {
            time: 0.0,
            position: [0.08, 0.1, 0.03125],
            rotation: [0.0; 3],
        },
        Keyframe {
            time: 0.1,
            position: [0.38, 0.1, 0.03125],
            rotation: [0.0; 3],
        },
    ];
    scene.obstacles = vec![paddle];
    let mut sim = GpuSimulation::new(device, queue, &scene).expect("valid");
    let n0 = sim.particle_count() as usize;
    let mut substeps = 0;
    let mut push = 0.0f32;
    for frame in 1..=6 {
        let s = sim.frame(device, queue, None).expect("stable");
        substeps += s.substeps;
        let (x, v) = sim.read_particles(device, queue).expect("readback");
        assert_eq!(x.len(), n0);
        let bad = violations(&scene, &x, sim.time());
        assert_eq!((bad, s.particles_in_solid), (0, 0), "frame {frame}");
        let front = scene.obstacles[0].placement_at(sim.time()).0[0] as f32 + dx as f32;
        let ahead: Vec<f32> = x
            .iter()
            .zip(&v)
            .filter(|(p, _)| p.x > front && p.x < front + 0.05)
            .map(|(_, v)| v.x)
            .collect();
        push = push.max(ahead.iter().sum::<f32>() / ahead.len().max(1) as f32);
    }
    // 0.3 m in 0.1 s = 3 m/s: at CFL 1 with dx = 1/32 at least 0.1·3·32 ≈ 10 substeps.
    assert!(
        substeps >= 10,
        "the solid speed limits the substep: {substeps} substeps"
    );
    assert!(push > 1.0, "liquid ahead of the paddle moves at {push} m/s");
}

/// A sphere resting in a still pool: the liquid stays at rest (spurious speed < 1e-5 m/s, the
/// GPU's hydrostatic bound) and no particle enters the sphere.
#[test]
fn pool_around_a_sphere_stays_at_rest_on_the_gpu() {
    let Some(ctx) = test_context() else { return };
    let (device, queue) = (&ctx.device, &ctx.queue);
    let dx = 0.01;
    let mut scene = tank([0.12, 0.12, 0.12], dx, [0.12, 0.1, 0.12]);
    scene.time.fps = 30.0;
    scene.obstacles = vec![Obstacle {
        shape: ObstacleShape::Sphere { radius: 0.027 },
        center: [0.063, 0.047, 0.058],
        rotation: [0.0; 3],
        keyframes: vec![],
    }];
    let mut sim = GpuSimulation::new(device, queue, &scene).expect("valid");
    assert!(
        (sim.particle_count() as usize) < 12 * 10 * 12 * 8 - 300,
        "seeding skips the sphere"
    );
    let mut worst = 0.0f64;
    for _ in 0..6 {
        let s = sim.frame(device, queue, None).expect("stable");
        worst = worst.max(s.max_speed);
        assert_eq!(s.particles_in_solid, 0);
        // A real solve ran (a grid closed everywhere would be at rest trivially).
        assert!(s.pressure_iterations > 0, "{s:?}");
    }
    let (x, _) = sim.read_particles(device, queue).expect("readback");
    assert_eq!(violations(&scene, &x, sim.time()), 0);
    eprintln!("GPU sphere in a still pool: max speed {worst:.3e} m/s");
    assert!(worst < 1e-5, "spurious speed {worst} m/s");
}

/// A dam break into a rotated box and a moving sphere, PCG and MGPCG: the GPU follows the CPU
/// backend (same substep plan, centre of mass within 1 % of the domain length, as the obstacle-free
/// dam-break comparison), keeps every particle out of the solids and reaches the tolerance; two GPU
/// runs (PCG) are bit-identical.
#[test]
fn obstacle_run_agrees_with_cpu_and_repeats_bit_for_bit() {
    let Some(ctx) = test_context() else { return };
    let (device, queue) = (&ctx.device, &ctx.queue);
    let mut scene = tank([0.32, 0.16, 0.04], 0.02, [0.1, 0.12, 0.04]);
    let mut block = boxed([0.2, 0.03, 0.02], [0.05, 0.06, 0.05]);
    block.rotation = [0.0, 35.0, 10.0];
    let mut ball = Obstacle {
        shape: ObstacleShape::Sphere { radius: 0.025 },
        center: [0.27, 0.1, 0.02],
        rotation: [0.0; 3],
        keyframes: vec![],
    };
    ball.keyframes = vec![
        Keyframe {
            time: 0.0,
            position: [0.27, 0.1, 0.02],
            rotation: [0.0; 3],
        },
        Keyframe {
            time: 0.2,
            position: [0.27, 0.04, 0.02],
            rotation: [0.0; 3],
        },
    ];
    scene.obstacles = vec![block, ball];
    let l = scene.domain.size[0];
    let com = |x: &[Vec3]| {
        let n = x.len() as f64;
        let s = x.iter().fold(glam::DVec3::ZERO, |a, p| a + p.as_dvec3());
        s / n
    };
    for solver in [PressureSolver::Pcg, PressureSolver::Mgpcg] {
        scene.solver.pressure = solver;
        let run = || {
            let mut gpu = GpuSimulation::new(device, queue, &scene).expect("valid");
            let mut cpu = CpuSimulation::new(&scene).expect("valid");
            for frame in 1..=3 {
                let gs = gpu.frame(device, queue, None).expect("GPU stable");
                let cs = cpu.advance_frame().expect("CPU stable");
                assert_eq!(gs.substeps, cs.substeps, "{solver:?} frame {frame}: plans");
                assert_eq!(gs.particles_in_solid, 0, "{solver:?} frame {frame}");
                assert!(
                    gs.pressure_residual <= scene.solver.tolerance * 2.0,
                    "{solver:?} frame {frame}: residual {}",
                    gs.pressure_residual
                );
                let (x, _) = gpu.read_particles(device, queue).expect("readback");
                assert_eq!(
                    violations(&scene, &x, gpu.time()),
                    0,
                    "{solver:?} frame {frame}"
                );
                let d = (com(&x) - com(cpu.positions())).abs();
                assert!(
                    d.x <= 0.01 * l && d.y <= 0.01 * l,
                    "{solver:?} frame {frame}: centre of mass differs by {d}"
                );
            }
            let (x, v) = gpu.read_particles(device, queue).expect("readback");
            x.iter()
                .chain(&v)
                .flat_map(|p| p.to_array().map(f32::to_bits))
                .collect::<Vec<_>>()
        };
        let one = run();
        // Determinism once (each run costs seconds on lavapipe).
        if solver == PressureSolver::Pcg {
            assert!(one == run(), "{solver:?}: two GPU runs differ");
        }
    }
}

/// Obstacles with the particles split into chunks (a device with a 64 KiB binding limit, as in
/// `gpu_chunks.rs`): a frame of a dam break into a static box and sphere keeps every particle out of them and
/// follows the one-chunk run within `gpu_chunks.rs`'s tolerances (positions 1e-5 m, velocities
/// 1e-4 m/s: the chunks only change P2G's summation order). A chunk bound to the wrong saved
/// positions would move particles by centimetres.
#[test]
fn chunked_obstacle_run_matches_one_chunk() {
    let Some(full) = test_context() else { return };
    let Some(small) = test_context_with_buffer_limits(64 << 10, 384 << 10) else {
        return;
    };
    let mut scene = tank([0.64, 0.32, 0.16], 0.02, [0.3, 0.28, 0.16]);
    scene.obstacles = vec![
        boxed([0.4, 0.04, 0.08], [0.06, 0.08, 0.08]),
        Obstacle {
            shape: ObstacleShape::Sphere { radius: 0.04 },
            center: [0.52, 0.1, 0.07],
            rotation: [0.0; 3],
            keyframes: vec![],
        },
    ];
    let mut one = GpuSimulation::new(&full.device, &full.queue, &scene).expect("one chunk");
    let mut split = GpuSimulation::new(&small.device, &small.queue, &scene).expect("chunks");
    assert_eq!(one.particles().len(), 1);
    assert!(
        split.particles().len() >= 3,
        "{} chunks",
        split.particles().len()
    );
    for frame in 1..=1 {
        let a = one.frame(&full.device, &full.queue, None).expect("stable");
        let b = split
            .frame(&small.device, &small.queue, None)
            .expect("stable");
        assert_eq!(
            (a.particles_in_solid, b.particles_in_solid),
            (0, 0),
            "frame {frame}"
        );
        let (xa, va) = one
            .read_particles(&full.device, &full.queue)
            .expect("readback");
        let (xb, vb) = split
            .read_particles(&small.device, &small.queue)
            .expect("readback");
        let dx = xa
            .iter()
            .zip(&xb)
            .map(|(p, q)| (*p - *q).length())
            .fold(0.0, f32::max);
        let dv = va
            .iter()
            .zip(&vb)
            .map(|(p, q)| (*p - *q).length())
            .fold(0.0, f32::max);
        assert!(
            dx <= 1e-5 && dv <= 1e-4,
            "frame {frame}: positions {dx} m, velocities {dv} m/s"
        );
        assert_eq!(violations(&scene, &xb, split.time()), 0, "frame {frame}");
    }
}
