//! Whole runs with obstacles on the GPU backend, the CPU tests' scenes on small grids:
//! a fast dam break against a one-cell wall and a fast paddle leave no particle inside a solid or
//! beyond it (checked at every frame with surge-core's exact distance, independently of the
//! GPU's own count), a pool around a sphere stays at rest, a short run with a rotated box and
//! a moving sphere agrees with the CPU backend, and so do a few substeps of the ghost-fluid surface
//! and surface tension around a sphere that cuts the liquid surface, and a ghost-fluid still pool
//! around a sphere that pierces its surface moves as slowly as the CPU's.

use glam::Vec3;
use surge_core::reference::tank;
use surge_core::{Keyframe, Obstacle, ObstacleSet, ObstacleShape, PressureSolver, Scene};
use surge_cpu::CpuSimulation;
use surge_gpu::GpuSimulation;
use surge_gpu::testing::{read, test_context, test_context_with_buffer_limits};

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
    for frame in 1..=6 {
        let s = sim.frame(device, queue, None).expect("stable");
        eprintln!(
            "frame {frame}: {} substeps, {} pressure iterations, residual {:.2e}, max speed {:.2e} m/s",
            s.substeps, s.pressure_iterations, s.pressure_residual, s.max_speed
        );
        worst = worst.max(s.max_speed);
        assert_eq!(s.particles_in_solid, 0);
        assert_eq!(s.pressure_unconverged, 0, "frame {frame}: {s:?}");
        // A real solve ran (a grid closed everywhere would be at rest trivially): the first
        // frame's, from p = 0. Later frames start from the last substep's pressure, which at rest
        // may already meet the tolerance (measured on the ghost-fluid surface: 48 iterations in
        // frame 1, none in frame 3's four substeps).
        if frame == 1 {
            assert!(s.pressure_iterations > 0, "{s:?}");
        }
    }
    let (x, _) = sim.read_particles(device, queue).expect("readback");
    assert_eq!(violations(&scene, &x, sim.time()), 0);
    eprintln!("GPU sphere in a still pool: max speed {worst:.3e} m/s");
    assert!(worst < 1e-5, "spurious speed {worst} m/s");
}

/// A still pool around a sphere that pierces its surface, under the ghost-fluid surface: the
/// CPU test's scene (`obstacles.rs`, `ghost_fluid_pool_around_a_piercing_sphere_stays_at_rest`)
/// for six frames. The level set mirrors the particles across the sphere and carries φ in from
/// the cells out of its reach as on the CPU (`ghost_phi.wgsl`), so the pool stays at rest within
/// the GPU's hydrostatic bound (1e-5 m/s; measured 4.8e-7 at most, the CPU 6.3e-7 over these frames). Without the carried
/// level set the GPU moved at 1.9e-2 m/s after one frame, as the CPU did.
#[test]
fn ghost_fluid_pool_around_a_piercing_sphere_stays_at_rest_on_the_gpu() {
    let Some(ctx) = test_context() else { return };
    let (device, queue) = (&ctx.device, &ctx.queue);
    let scene = surge_core::reference::piercing_sphere_pool();
    let mut gpu = GpuSimulation::new(device, queue, &scene).expect("valid");
    let mut speeds = Vec::new();
    for _ in 0..6 {
        let g = gpu.frame(device, queue, None).expect("GPU stable");
        assert_eq!(g.particles_in_solid, 0);
        // A real solve ran (later frames may start from a pressure that already holds).
        assert!(g.frame > 1 || g.pressure_iterations > 0, "{g:?}");
        speeds.push(format!("{:.3e}", g.max_speed));
        assert!(
            g.max_speed < 1e-5,
            "frame {}: spurious speed {speeds:?} m/s",
            g.frame
        );
    }
    let (x, _) = gpu.read_particles(device, queue).expect("readback");
    assert_eq!(violations(&scene, &x, gpu.time()), 0);
    eprintln!(
        "GPU piercing sphere in a still pool, ghost fluid: max speed per frame {} m/s",
        speeds.join(" ")
    );
}

/// Two of the CPU's still pools around obstacles (`obstacles.rs`,
/// `ghost_fluid_pools_around_obstacles_stay_at_rest`) on the GPU, six frames each: a tilted box,
/// whose waterline cells find their level set only along a direction towards the solid, and a
/// vertical cylinder 2 cells from the side walls, whose cut cells the liquid fill used to fill
/// above the waterline (`solid_grid.wgsl`'s `fill`). Both stay at rest within the GPU's
/// hydrostatic bound of 1e-5 m/s (measured on lavapipe 2.5e-6 and 4.8e-7; the CPU's f64 solve
/// 7.9e-7 and 8.3e-7).
#[test]
fn ghost_fluid_pools_around_a_tilted_box_and_a_cylinder_stay_at_rest_on_the_gpu() {
    let Some(ctx) = test_context() else { return };
    let (device, queue) = (&ctx.device, &ctx.queue);
    let cases = surge_core::reference::still_pool_obstacles()
        .into_iter()
        .filter(|(name, _)| ["tilted box", "vertical cylinder"].contains(name))
        .collect::<Vec<_>>();
    assert_eq!(cases.len(), 2, "both cases are in the reference list");
    for (name, obstacle) in cases {
        let mut scene = surge_core::reference::piercing_sphere_pool();
        scene.obstacles = vec![obstacle];
        let mut gpu = GpuSimulation::new(device, queue, &scene).expect("valid");
        let mut worst = 0.0f64;
        for _ in 0..6 {
            let g = gpu.frame(device, queue, None).expect("GPU stable");
            assert_eq!(g.particles_in_solid, 0, "{name}");
            worst = worst.max(g.max_speed);
        }
        let (x, _) = gpu.read_particles(device, queue).expect("readback");
        assert_eq!(violations(&scene, &x, gpu.time()), 0, "{name}");
        eprintln!("GPU {name} in a still pool, ghost fluid: max speed {worst:.3e} m/s");
        assert!(worst < 1e-5, "{name}: spurious speed {worst} m/s");
    }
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

/// How the GPU's substep differs from the CPU's: the largest pressure difference (Pa), the
/// largest difference of the projected face velocities next to a fluid cell (m/s), both sides'
/// largest values, the GPU's divergence after the projection and its bound (1/s), and the scales
/// the solver tolerance allows them.
#[derive(Debug, Default)]
struct TwinGap {
    p_err: f64,
    p_max: f64,
    u_err: f64,
    u_max: f64,
    divergence: f64,
    bound: f64,
    /// tol·‖b‖∞, the residual both solves may leave, Pa.
    residual: f64,
    /// The velocity that residual's pressure moves a face by in one substep, (Δt/(ρΔx))·tol·‖b‖∞.
    u_residual: f64,
    /// The largest level-set difference over the surface band cells, in cells, and how many band
    /// cells were compared (summed over the substeps).
    phi_err: f64,
    band_cells: usize,
    /// The largest velocity difference times its face's θ (the projection divides a fluid–air
    /// face's pressure difference by θ, and with it the pressures' difference), m/s.
    u_err_theta: f64,
}

/// The ghost-fluid surface (and with `sigma` > 0 surface tension) with a sphere straddling the
/// liquid surface, on both backends from the same particles: `substeps` substeps of 5 ms, after
/// each of which the GPU's pressure and projected velocities are compared with the CPU's and its
/// divergence after projection is checked against the solver tolerance. Returns the worst gaps.
fn ghost_twin_with_sphere(
    ctx: &surge_gpu::GpuContext,
    pipelines: &mut Option<std::sync::Arc<surge_gpu::Pipelines>>,
    solver: PressureSolver,
    sigma: f64,
    substeps: usize,
) -> TwinGap {
    use surge_core::CellType;
    let (device, queue) = (&ctx.device, &ctx.queue);
    let dx = 0.01;
    // 16×16×8 cells; the liquid fills the lower left, its surface tilted and rippled so that the
    // faces' θ spread over (0, 1], and the sphere cuts the surface, so fluid–air faces have
    // fractional open fractions.
    let mut scene = tank([0.16, 0.16, 0.08], dx, [0.12, 0.13, 0.08]);
    scene.solver.free_surface = surge_core::FreeSurface::GhostFluid;
    scene.solver.pressure = solver;
    scene.physics.volume_correction = 0.0;
    scene.physics.surface_tension = sigma;
    if sigma > 0.0 {
        // Without gravity the pressure is the jump's and the inflow's alone, so that an error in
        // the jump is not lost beside the hydrostatic pressure.
        scene.physics.gravity = [0.0; 3];
    }
    scene.obstacles = vec![Obstacle {
        shape: ObstacleShape::Sphere { radius: 0.033 },
        center: [0.071, 0.097, 0.043],
        rotation: [0.0; 3],
        keyframes: vec![],
    }];
    let positions: Vec<Vec3> = surge_cpu::seed::seed_particles(&scene)
        .into_iter()
        .filter(|x| {
            let top = 0.085 + 0.25 * (0.12 - x.x) * 0.3 + 0.006 * (x.z * 97.0).sin();
            x.y < top
        })
        .collect();
    // A flow towards the sphere and up, so that the solve has a divergence to remove; with
    // surface tension the liquid starts at rest, so that the pressure is the jump's alone (a few
    // Pa, which an inflow's hundreds would hide).
    let velocities: Vec<Vec3> = positions
        .iter()
        .map(|x| match sigma > 0.0 {
            true => Vec3::ZERO,
            false => Vec3::new(0.3, 0.2 * (x.x * 40.0).sin(), 0.1 * (x.y * 60.0).cos()),
        })
        .collect();
    let mut cpu = CpuSimulation::from_particles(&scene, positions.clone(), velocities.clone())
        .expect("valid");
    let mut gpu = match pipelines {
        Some(p) => GpuSimulation::from_particles_with_pipelines(
            device,
            queue,
            &scene,
            &positions,
            &velocities,
            p,
        ),
        None => GpuSimulation::from_particles(device, queue, &scene, &positions, &velocities),
    }
    .expect("the GPU runs the ghost-fluid surface with obstacles");
    *pipelines = Some(gpu.pipelines().clone());
    let grid = scene.grid();
    let cells = grid.cell_count();
    let counts = [0, 1, 2].map(|a| grid.face_count(a));
    let faces: usize = counts.iter().sum();
    let mut gap = TwinGap::default();
    for step in 0..substeps {
        let dt = 0.005;
        let cs = cpu.step(dt).expect("CPU stable");
        let gs = gpu.step_by(device, queue, dt).expect("GPU stable");
        assert_eq!(gs.particles_in_solid, 0, "{solver:?} σ {sigma} step {step}");
        let f = gpu.field();
        let p_gpu: Vec<f32> = read(device, queue, &f.pressure, cells).expect("p");
        let u_gpu: Vec<f32> = read(device, queue, &f.velocity, faces).expect("u");
        let theta: Vec<f32> = read(
            device,
            queue,
            gpu.ghost_theta().expect("ghost fluid"),
            faces,
        )
        .expect("θ");
        // The level set beside the sphere (mirrored particles, φ carried in from out of its
        // reach): in the surface band, where it is computed, the GPU's equals the CPU's.
        let phi_gpu: Vec<f32> =
            read(device, queue, gpu.ghost_phi().expect("ghost fluid"), cells).expect("φ");
        let phi_cpu = cpu.ghost_phi().expect("ghost fluid");
        for (c, (a, b)) in phi_cpu.iter().zip(&phi_gpu).enumerate() {
            if surge_cpu::ghost::in_band(&grid, &cpu.field().cell_type, c) {
                gap.phi_err = gap.phi_err.max(f64::from((a - b).abs()) / dx);
                gap.band_cells += 1;
            }
        }
        // The velocity a pressure residual moves a face by in one substep: (Δt/(ρΔx))·tol·‖b‖∞
        // (set below), over θ across a fluid–air face, where the projection divides by θ.
        let mut u_ratio = 0.0f64;
        let cf = cpu.field();
        let types = &cf.cell_type;
        for (c, (a, b)) in cf.pressure.iter().zip(&p_gpu).enumerate() {
            if types[c] == CellType::Fluid {
                gap.p_err = gap.p_err.max((a - f64::from(*b)).abs());
                gap.p_max = gap.p_max.max(a.abs());
            }
        }
        // The faces the projection wrote: those next to a fluid cell (either side).
        let mut base = 0;
        for axis in 0..3 {
            let fd = grid.face_dims(axis);
            for k in 0..fd[2] {
                for j in 0..fd[1] {
                    for i in 0..fd[0] {
                        let n = [i, j, k][axis];
                        if n == 0 || n == grid.dims[axis] {
                            continue;
                        }
                        let mut lo = [i, j, k];
                        lo[axis] -= 1;
                        let a = grid.cell_index(lo[0], lo[1], lo[2]);
                        let b = grid.cell_index(i, j, k);
                        if types[a] != CellType::Fluid && types[b] != CellType::Fluid {
                            continue;
                        }
                        let l = grid.face_index(axis, i, j, k);
                        let u_cpu = cf.velocity[axis][l];
                        let err = f64::from((u_cpu - u_gpu[base + l]).abs());
                        gap.u_err = gap.u_err.max(err);
                        u_ratio = u_ratio.max(err * f64::from(theta[base + l]));
                        gap.u_max = gap.u_max.max(f64::from(u_cpu.abs()));
                    }
                }
            }
            base += counts[axis];
        }
        // The divergence after projection. The projection leaves each fluid cell the outflow
        // (Δt/(ρΔx))·r of the solve's residual r = b − Ap, so with ‖r‖∞ ≤ tol·‖b‖∞ it is at
        // most tol·‖b‖∞·Δt/(ρΔx²), plus f32 round-off of the face velocities over a cell (the
        // CPU test's allowance). ‖b‖∞ is the GPU's right-hand side: the divergence's share alone
        // gives the divergence before the projection, and surface tension's jumps add to it.
        let b: Vec<f32> = read(device, queue, &gpu.scratch().rhs, cells).expect("rhs");
        let b_max = b.iter().fold(0.0f64, |m, x| m.max(f64::from(x.abs())));
        let density = scene.physics.density;
        let scale = dt / (density * dx * dx);
        assert!(
            b_max * scale >= 0.99 * cs.divergence_before,
            "{solver:?} σ {sigma} step {step}: ‖b‖ {b_max} below the divergence before ({})",
            cs.divergence_before
        );
        let roundoff = 8.0 * f64::from(f32::EPSILON) * gap.u_max.max(1.0) / dx;
        let bound = scene.solver.tolerance * b_max * scale + roundoff;
        assert!(
            cs.max_divergence <= bound,
            "CPU {solver:?} σ {sigma} step {step}: divergence {} > {bound}",
            cs.max_divergence
        );
        assert!(
            gs.max_divergence <= bound,
            "GPU {solver:?} σ {sigma} step {step}: divergence {} > {bound} (CPU {}, before {})",
            gs.max_divergence,
            cs.max_divergence,
            cs.divergence_before
        );
        gap.bound = gap.bound.max(bound);
        gap.residual = gap.residual.max(scene.solver.tolerance * b_max);
        let u_residual = scene.solver.tolerance * b_max * dt / (density * dx);
        gap.u_residual = gap.u_residual.max(u_residual);
        gap.u_err_theta = gap.u_err_theta.max(u_ratio);
        gap.divergence = gap.divergence.max(gs.max_divergence);
    }
    // No particle entered the sphere.
    let (x, _) = gpu.read_particles(device, queue).expect("readback");
    assert_eq!(violations(&scene, &x, gpu.time()), 0);
    gap
}

/// The ghost-fluid surface and surface tension with an obstacle on the GPU, as the CPU's twin
/// (`SolidField::project_ghost`, `ghost::add_ghost_diagonal` and `tension::add_jump` with the open
/// fractions): a sphere cutting a rippled liquid surface on a 16×16×8 grid, three substeps with
/// MGPCG, PCG, and MGPCG with surface tension in zero gravity from rest.
///
/// Tolerances, and why: both backends stop their solves at ‖r‖∞ ≤ tol·‖b‖∞ (the GPU in f32, the
/// CPU in f64), so their pressures may differ by what such a residual moves p by, a few times
/// tol·‖b‖∞ on this small grid (measured 0.5 to 8.4 times, MGPCG the most; asserted within 10 times), and the
/// projected velocities next to the liquid by (Δt/(ρΔx)) times that over the face's θ, since the
/// projection divides a fluid–air face's pressure difference by θ (measured 0.55 to 8.0 times;
/// within 10 times; a cut cell inside the sphere just above a filled one has θ at its floor, and
/// its face moves at 8 m/s). With surface tension ‖b‖∞ is dominated by the jump over small θ (w·p_Γ/θ),
/// so these bounds are looser than max|p| suggests; an error in the jump's weights or θ moves p
/// by the jump itself, some 25 times the pressure bound. The divergence after the projection is
/// at most tol·‖b‖∞·Δt/(ρΔx²) plus round-off on both backends, which fails as soon as the
/// projection's θ, jump or weights do not match the solved system's. The level set in the
/// surface band, mirrored across the sphere and carried in beside it, agrees within 1e-4Δx.
#[test]
fn ghost_fluid_and_tension_with_a_sphere_match_cpu_twin() {
    let Some(ctx) = test_context() else { return };
    let mut pipelines = None;
    for (solver, sigma) in [
        (PressureSolver::Mgpcg, 0.0),
        (PressureSolver::Pcg, 0.0),
        (PressureSolver::Mgpcg, surge_core::reference::WATER_SIGMA),
    ] {
        let started = std::time::Instant::now();
        let g = ghost_twin_with_sphere(&ctx, &mut pipelines, solver, sigma, 3);
        eprintln!(
            "ghost twin with a sphere, {solver:?}, σ {sigma}: max|p| {:.4} Pa, GPU−CPU {:.2e} Pa \
             ({:.1e} of max, {:.2} tol·‖b‖); max|u| {:.4} m/s, GPU−CPU {:.2e} m/s ({:.1e} of max, \
             {:.2} of its scale, times θ); GPU divergence {:.2e} 1/s (bound {:.2e}); level set \
             GPU−CPU {:.1e}Δx over {} band cells; {:.1} s",
            g.p_max,
            g.p_err,
            g.p_err / g.p_max,
            g.p_err / g.residual,
            g.u_max,
            g.u_err,
            g.u_err / g.u_max,
            g.u_err_theta / g.u_residual,
            g.divergence,
            g.bound,
            g.phi_err,
            g.band_cells,
            started.elapsed().as_secs_f64()
        );
        assert!(g.p_max > 0.0 && g.u_max > 0.0, "{g:?}");
        // The same sums in the same order in f32, but the GPU's division and square root may
        // round differently: a few ulp of φ. A different image or extension source moves φ by
        // 0.01Δx and more.
        assert!(
            g.band_cells > 0 && g.phi_err <= 1e-4,
            "{solver:?} σ {sigma}: {g:?}"
        );
        assert!(g.p_err <= 10.0 * g.residual, "{solver:?} σ {sigma}: {g:?}");
        assert!(
            g.u_err_theta <= 10.0 * g.u_residual,
            "{solver:?} σ {sigma}: {g:?}"
        );
    }
}
