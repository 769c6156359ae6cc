//! Obstacles on the CPU backend: no particle ever ends a substep inside a solid or
//! outside the domain (a fast dam break against a wall one cell thick, a fast paddle), the solid's
//! velocity drives the liquid, and a pool around a sphere stays at rest.
//!
//! Containment is checked here independently of the simulation's own `particles_in_solid` count:
//! with surge-core's exact signed distance of the scene's obstacles at the simulation time.

use glam::Vec3;
use surge_core::reference::tank;
use surge_core::{Keyframe, Obstacle, ObstacleSet, ObstacleShape, Scene};
use surge_cpu::CpuSimulation;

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

/// The substep a frame of `sim` would take now: the CFL step with the solids' speed included.
fn substep(sim: &CpuSimulation) -> f64 {
    let scene = sim.scene();
    let dx = scene.domain.cell_size;
    let t = sim.time();
    let solid = sim.solid_speed(t, t + 1.0 / scene.time.fps);
    let cfl = sim.cfl_dt();
    let solid_dt = if solid > 0.0 {
        scene.time.cfl * dx / solid
    } else {
        f64::INFINITY
    };
    cfl.min(solid_dt).min(1.0 / scene.time.fps)
}

/// A liquid block thrown at 4 m/s against a wall one cell thick (aligned with the grid, so its
/// faces lie exactly on grid faces) with CFL 3: particles cross three cells per substep, enough to
/// jump the wall without the path check. None ends inside the wall or beyond it.
#[test]
fn fast_dam_break_never_crosses_a_one_cell_wall() {
    let dx = 1.0 / 64.0;
    let mut scene = tank([0.5, 0.25, 0.0625], dx, [0.2, 0.2, 0.0625]);
    scene.time.cfl = 3.0;
    let wall_lo = 20.0 * dx;
    scene.obstacles = vec![boxed([wall_lo + 0.5 * dx, 0.125, 0.03125], [dx, 0.5, 0.2])];
    let positions = surge_cpu::seed::seed_particles(&scene);
    let velocities = vec![Vec3::new(4.0, 0.0, 0.0); positions.len()];
    let n0 = positions.len();
    let mut sim = CpuSimulation::from_particles(&scene, positions, velocities).expect("valid");
    let mut reached = 0.0f32;
    for step in 0..30 {
        let dt = substep(&sim);
        let s = sim.step(dt).expect("stable");
        let bad = violations(&scene, sim.positions(), sim.time());
        let past = sim
            .positions()
            .iter()
            .filter(|x| x.x >= wall_lo as f32)
            .count();
        assert_eq!(
            (bad, past, s.particles_in_solid),
            (0, 0, 0),
            "step {step}: in solid, past the wall, reported"
        );
        reached = reached.max(sim.positions().iter().map(|x| x.x).fold(0.0, f32::max));
    }
    assert_eq!(sim.positions().len(), n0);
    // The liquid did reach the wall (so the test could fail).
    assert!(
        reached > (wall_lo - 0.5 * dx) as f32,
        "front at {reached}, wall at {wall_lo}"
    );
}

/// A paddle two cells thick sweeps through a pool at 3 m/s (1.5 cells per CFL-1 substep at the
/// solid's speed): no particle ends a substep inside it, and the liquid ahead is pushed along.
#[test]
fn fast_paddle_never_holds_a_particle_and_pushes_the_liquid() {
    let dx = 1.0 / 64.0;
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
            rotation: [0.0, 0.0, 0.0],
        },
    ];
    scene.obstacles = vec![paddle];
    let mut sim = CpuSimulation::new(&scene).expect("valid");
    let n0 = sim.positions().len();
    let mut push = 0.0f32;
    let mut steps = 0;
    while sim.time() < 0.1 {
        let dt = substep(&sim).min(0.1 - sim.time() + 1e-9);
        let s = sim.step(dt).expect("stable");
        steps += 1;
        let bad = violations(&scene, sim.positions(), sim.time());
        assert_eq!(
            (bad, s.particles_in_solid),
            (0, 0),
            "substep {steps} at t = {}",
            sim.time()
        );
        // Mean x-velocity of the liquid ahead of the paddle.
        let front = scene.obstacles[0].placement_at(sim.time()).0[0] as f32 + dx as f32;
        let ahead: Vec<f32> = sim
            .positions()
            .iter()
            .zip(sim.velocities())
            .filter(|(x, _)| x.x > front && x.x < front + 0.05)
            .map(|(_, v)| v.x)
            .collect();
        push = push.max(ahead.iter().sum::<f32>() / ahead.len().max(1) as f32);
    }
    assert_eq!(sim.positions().len(), n0);
    assert!(
        steps >= 20,
        "the solid speed limits the substep: {steps} substeps"
    );
    // The solid's velocity enters the boundary condition: the liquid just ahead moves with it.
    assert!(push > 1.0, "liquid ahead of the paddle moves at {push} m/s");
}

/// A sphere resting in a still pool: the liquid stays at rest (the spurious-speed
/// target of docs/ARCHITECTURE.md, "Targets", as for the hydrostatic tank) and no particle enters
/// the sphere.
///
/// This does not separate face fractions from a staircase: the hydrostatic pressure is the exact
/// solution of the weighted system for *any* face weights (`A p = D W G p` and `G p` cancels
/// gravity on every face), so weights forced to 0/1 stay at rest too (measured: 1.8e-6 m/s against
/// 1.1e-6 m/s here). What does fail with a staircase is the geometry the weights encode, tested in
/// surge-core (`face_fractions_measure_a_sphere_section`). What this test does catch is a wrong
/// cut-cell classification: an empty cell inside the sphere left AIR puts p = 0 inside the liquid,
/// which drains the pool into the sphere.
#[test]
fn pool_around_a_sphere_stays_at_rest() {
    let worst = pool_around_a_sphere(surge_core::FreeSurface::CellCentre);
    eprintln!("sphere in a still pool: max speed {worst:.3e} m/s");
    assert!(worst < 1e-5, "spurious speed {worst} m/s");
}

/// [`pool_around_a_sphere_stays_at_rest`] under the ghost-fluid surface: the sphere's top lies
/// 0.032 m below the surface, beyond the reach of the level set's kernel, so its mirror images
/// (`surge_cpu::ghost::cell_phi_with_solids`) are never searched for and the pool stays at rest
/// as without the sphere (measured 8e-7 m/s).
#[test]
fn ghost_fluid_pool_around_a_sphere_stays_at_rest() {
    let worst = pool_around_a_sphere(surge_core::FreeSurface::GhostFluid);
    eprintln!("sphere in a still pool, ghost fluid: max speed {worst:.3e} m/s");
    assert!(worst < 1e-5, "spurious speed {worst} m/s");
}

/// Ten frames of a still pool around a submerged sphere; the largest particle speed, m/s.
fn pool_around_a_sphere(free_surface: surge_core::FreeSurface) -> f64 {
    let dx = 0.01;
    let mut scene = tank([0.16, 0.16, 0.16], dx, [0.16, 0.13, 0.16]);
    scene.time.fps = 30.0;
    scene.solver.free_surface = free_surface;
    scene.obstacles = vec![Obstacle {
        shape: ObstacleShape::Sphere { radius: 0.037 },
        center: [0.083, 0.061, 0.078],
        rotation: [0.0; 3],
        keyframes: vec![],
    }];
    let mut sim = CpuSimulation::new(&scene).expect("valid");
    let full = 16 * 13 * 16 * 8;
    assert!(
        sim.positions().len() < full - 1000,
        "seeding skips the sphere"
    );
    let mut worst = 0.0f64;
    for _ in 0..10 {
        let s = sim.advance_frame().expect("stable");
        worst = worst.max(s.max_speed);
        assert_eq!(s.particles_in_solid, 0);
    }
    assert_eq!(violations(&scene, sim.positions(), sim.time()), 0);
    worst
}

/// A still pool 6 cells deep around a sphere of radius 2 cells whose centre lies a cell below the
/// surface, under the ghost-fluid surface, for one second: it stays at rest below 1e-6 m/s
/// (measured 7.6e-7; the cell-centre surface 6.5e-7). Beside the sphere the level set's kernel
/// finds no particles inside it. Without a correction x̄ moved away from the sphere, eight cut
/// cells at the waterline had φ > 0 at their centres (θ = THETA_MIN, p ≈ 0 inside the liquid) and
/// the pool moved at 0.27 m/s after one frame, 0.62 m/s within the second; with the particles'
/// mirror images across the sphere alone, at 1.9e-2 m/s after one frame and 4.0e-2 m/s at most
/// (the images of the seeding lattice across a curved surface are no lattice). The level set
/// carried in from the cells out of the sphere's reach (`surge_cpu::ghost`, "Obstacles") places
/// the surface beside the sphere exactly where it lies elsewhere.
#[test]
fn ghost_fluid_pool_around_a_piercing_sphere_stays_at_rest() {
    let scene = surge_core::reference::piercing_sphere_pool();
    let mut sim = CpuSimulation::new(&scene).expect("valid");
    let (mut worst, mut first, mut last) = (0.0f64, 0.0f64, 0.0f64);
    for f in 0..30 {
        let s = sim.advance_frame().expect("stable");
        assert_eq!(s.particles_in_solid, 0);
        worst = worst.max(s.max_speed);
        if f == 0 {
            first = s.max_speed;
        }
        last = s.max_speed;
    }
    assert_eq!(violations(&scene, sim.positions(), sim.time()), 0);
    eprintln!(
        "piercing sphere in a still pool, ghost fluid: max speed {first:.3e} m/s after one \
         frame, {worst:.3e} m/s over one second, {last:.3e} m/s at its end"
    );
    assert!(
        worst < 1e-6,
        "spurious speed {worst} m/s (last frame {last})"
    );
}

/// Still pools around obstacles of every kind that pierce the surface or lie just under it, under
/// the ghost-fluid surface, one second each: every one stays at rest below 1e-6 m/s (measured
/// 5.7e-7 to 8.3e-7; with the cell-centre surface 5.6e-7 to 9.9e-7). Each case failed a measure
/// of the level set beside solids (`surge_cpu::ghost`, "Obstacles") before it was there:
/// - a box and a vertical cylinder piercing the surface 2 cells from the side walls, where no
///   cell out of the solid's reach lies along the axis away from it (1.2e-2 and 8.0e-2 m/s when
///   only that axis was searched; the cylinder's cut cells were also filled above the waterline);
/// - a box turned about the vertical, a tilted one and a sphere beside a wall, whose cut cells
///   the liquid fill of the classification filled above the waterline (7.5e-2, 2.1e-1, 7.8e-2
///   m/s);
/// - a box's level top one and half a cell under the surface (2.4e-2 and 8.5e-2 m/s), and one 18
///   cells long, whose edge rows lie 12 cells from any cell out of its reach (1.9e-2 m/s while
///   `GHOST_EXTEND_STEPS` was 6).
#[test]
fn ghost_fluid_pools_around_obstacles_stay_at_rest() {
    let cases = surge_core::reference::still_pool_obstacles();
    let mut failures = Vec::new();
    for (name, obstacle) in cases {
        // The piercing-sphere pool's tank: 24×12×8 cells of 1 cm, 6 cells deep.
        let mut scene = surge_core::reference::piercing_sphere_pool();
        scene.obstacles = vec![obstacle];
        let mut sim = CpuSimulation::new(&scene).expect("valid");
        let mut worst = 0.0f64;
        for _ in 0..30 {
            let s = sim.advance_frame().expect("stable");
            assert_eq!(s.particles_in_solid, 0, "{name}");
            worst = worst.max(s.max_speed);
        }
        assert_eq!(violations(&scene, sim.positions(), sim.time()), 0, "{name}");
        eprintln!("{name}, ghost fluid: max speed {worst:.3e} m/s over one second");
        if worst >= 1e-6 {
            failures.push(format!("{name}: {worst:.3e} m/s"));
        }
    }
    assert!(failures.is_empty(), "not at rest: {failures:?}");
}

/// Determinism with obstacles, and the multigrid solver on the weighted system: a dam break into a
/// rotated box and a moving sphere gives bit-identical particles on one and two rayon threads,
/// keeps every particle out of the solids, and MGPCG reaches the tolerance on the weighted system
/// (its Galerkin coarse levels take the face weights from the fine matrix).
#[test]
fn obstacle_runs_do_not_depend_on_thread_count() {
    let mut scene = tank([0.32, 0.16, 0.08], 0.01, [0.1, 0.12, 0.08]);
    scene.solver.pressure = surge_core::PressureSolver::Mgpcg;
    let mut block = boxed([0.2, 0.03, 0.04], [0.05, 0.06, 0.05]);
    block.rotation = [0.0, 35.0, 10.0];
    let mut ball = Obstacle {
        shape: ObstacleShape::Sphere { radius: 0.025 },
        center: [0.27, 0.1, 0.04],
        rotation: [0.0; 3],
        keyframes: vec![],
    };
    ball.keyframes = vec![
        Keyframe {
            time: 0.0,
            position: [0.27, 0.1, 0.04],
            rotation: [0.0; 3],
        },
        Keyframe {
            time: 0.2,
            position: [0.27, 0.03, 0.04],
            rotation: [0.0; 3],
        },
    ];
    scene.obstacles = vec![block, ball];
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        pool.install(|| {
            let mut sim = CpuSimulation::new(&scene).expect("valid");
            for _ in 0..8 {
                let s = sim.advance_frame().expect("stable");
                assert_eq!(s.particles_in_solid, 0, "frame {}", s.frame);
                assert!(s.pressure_residual <= scene.solver.tolerance, "{s:?}");
            }
            assert_eq!(violations(&scene, sim.positions(), sim.time()), 0);
            sim.positions()
                .iter()
                .chain(sim.velocities())
                .flat_map(|x| x.to_array().map(f32::to_bits))
                .collect::<Vec<_>>()
        })
    };
    let one = run(1);
    assert!(one == run(2), "1 vs 2 threads differ");
}

/// The ghost-fluid surface with obstacles (face weights `w/θ` and the projection divided by θ;
/// the GPU's twin is `gpu_obstacle_runs.rs`'s `ghost_fluid_and_tension_with_a_sphere_match_cpu_twin`): a dam break around a sphere, whose
/// cut faces have fractional weights. Every substep's divergence after projection stays within the
/// solver tolerance of the divergence before it (plus f32 round-off), which holds only if the
/// θ-scaled projection matches the weighted ghost-fluid matrix, and no particle enters the sphere.
#[test]
fn ghost_fluid_dam_break_around_a_sphere_is_divergence_free() {
    let dx = 0.01;
    let mut scene = tank([0.32, 0.16, 0.08], dx, [0.1, 0.12, 0.08]);
    scene.solver.free_surface = surge_core::FreeSurface::GhostFluid;
    scene.obstacles = vec![Obstacle {
        shape: ObstacleShape::Sphere { radius: 0.033 },
        center: [0.163, 0.035, 0.041],
        rotation: [0.0; 3],
        keyframes: vec![],
    }];
    let mut sim = CpuSimulation::new(&scene).expect("valid");
    let mut front = 0.0f32;
    for step in 0..60 {
        let dt = substep(&sim);
        let s = sim.step(dt).expect("stable");
        let max_u = sim
            .velocities()
            .iter()
            .map(|v| v.abs().max_element())
            .fold(0.0f32, f32::max);
        let roundoff = 8.0 * f64::from(f32::EPSILON) * f64::from(max_u.max(1.0)) / dx;
        let bound = scene.solver.tolerance * s.divergence_before + roundoff;
        assert!(
            s.max_divergence <= bound,
            "step {step}: divergence {} > {bound} (before: {})",
            s.max_divergence,
            s.divergence_before
        );
        assert_eq!(
            violations(&scene, sim.positions(), sim.time()),
            0,
            "step {step}"
        );
        front = front.max(sim.positions().iter().map(|x| x.x).fold(0.0, f32::max));
    }
    // The liquid reached the sphere (its near side at 0.13 m), so the cut faces were used.
    assert!(front > 0.13, "front only reached {front} m");
}
