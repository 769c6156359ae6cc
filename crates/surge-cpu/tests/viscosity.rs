//! Viscosity: the decay of a viscous Taylor–Green vortex against its analytic
//! rate, the stability of honey-like viscosity at the CFL step, and the no-op at ν = 0.

use glam::Vec3;
use surge_core::reference::{kinetic_energy, tank};
use surge_core::{Scene, Transfer, WallSlip};
use surge_cpu::CpuSimulation;

/// A closed n×n×1 box of side `l` full of liquid, no gravity, pure FLIP (the transfers then add
/// little dissipation of their own), free-slip walls, viscosity `nu`.
fn taylor_green_scene(n: usize, l: f64, nu: f64) -> Scene {
    let dx = l / n as f64;
    let mut scene = tank([l, l, dx], dx, [l, l, dx]);
    scene.physics.gravity = [0.0; 3];
    scene.physics.viscosity = nu;
    scene.physics.viscous_walls = WallSlip::FreeSlip;
    scene.solver.transfer = Transfer::Flip;
    scene.solver.flip_ratio = 1.0;
    scene.solver.tolerance = 1e-8;
    scene
}

/// The 2D Taylor–Green vortex u = U sin(kx)cos(ky), v = −U cos(kx)sin(ky), k = π/L: divergence
/// free, tangent to the walls, an exact Navier–Stokes solution in a free-slip box whose velocity
/// decays as exp(−2νk²t) (so its energy as exp(−4νk²t)).
fn taylor_green(x: Vec3, l: f64, speed: f32) -> Vec3 {
    let k = (std::f64::consts::PI / l) as f32;
    Vec3::new(
        speed * (k * x.x).sin() * (k * x.y).cos(),
        -speed * (k * x.x).cos() * (k * x.y).sin(),
        0.0,
    )
}

/// Least-squares slope of `y` against `x`.
fn slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    let (mx, my) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), &(x, y)| (a + x / n, b + y / n));
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for &(x, y) in points {
        sxy += (x - mx) * (y - my);
        sxx += (x - mx) * (x - mx);
    }
    sxy / sxx
}

/// Fits the velocity decay rate of the vortex over `steps` substeps of `dt`: half the slope of
/// ln(kinetic energy). Returns (measured rate, 2νk²).
fn taylor_green_rate(n: usize, nu: f64, dt: f64, steps: u32) -> (f64, f64) {
    let l = 0.24;
    let scene = taylor_green_scene(n, l, nu);
    let positions = surge_cpu::seed::seed_particles(&scene);
    let velocities: Vec<Vec3> = positions
        .iter()
        .map(|&x| taylor_green(x, l, 0.01))
        .collect();
    let mut sim = CpuSimulation::from_particles(&scene, positions, velocities).expect("valid");
    let mut samples = vec![(0.0, kinetic_energy(sim.velocities()).ln())];
    for s in 1..=steps {
        let st = sim.step(dt).expect("stable");
        assert_eq!(st.viscosity_iterations > 0, nu > 0.0, "step {s}: {st:?}");
        assert!(st.viscosity_residual <= 1e-8, "step {s}: {st:?}");
        samples.push((f64::from(s) * dt, kinetic_energy(sim.velocities()).ln()));
    }
    let k = std::f64::consts::PI / l;
    (-0.5 * slope(&samples), 2.0 * nu * k * k)
}

/// The decay rate of a viscous Taylor–Green vortex matches exp(−2νk²t) within 5 %.
/// νΔt k² = 0.0086 per step keeps backward Euler's own rate error (≈ νk²Δt) under 1 %; over the
/// run the velocity falls to e^−0.7.
#[test]
fn taylor_green_decays_at_the_analytic_rate() {
    let (nu, dt, steps) = (1e-3, 0.05, 40);
    let (rate, want) = taylor_green_rate(24, nu, dt, steps);
    let err = (rate / want - 1.0).abs();
    eprintln!(
        "Taylor–Green 24²: rate {rate:.5} 1/s, 2νk² = {want:.5} 1/s, off by {:.2} %",
        err * 100.0
    );
    assert!(err < 0.05, "rate {rate} vs {want} ({:.1} %)", err * 100.0);
    // And the inviscid run keeps its energy far better: the decay above is the viscosity's.
    let (inviscid, _) = taylor_green_rate(24, 0.0, dt, 10);
    assert!(
        inviscid.abs() < 0.05 * want,
        "inviscid decay {inviscid} 1/s"
    );
}

/// Honey (ν = 1 m²/s) at the normal CFL step, where explicit diffusion would need
/// νΔt/Δx² ≤ 1/6 and gets ≈ 10²: a spinning vortex never speeds up, and a falling block of
/// honey never outruns free fall; nothing blows up.
#[test]
fn honey_is_stable_at_the_cfl_step() {
    // The vortex, no gravity: the fastest particle only slows down, frame after frame.
    let l = 0.16;
    let mut scene = taylor_green_scene(16, l, 1.0);
    scene.physics.viscous_walls = WallSlip::NoSlip;
    scene.time.fps = 30.0;
    let positions = surge_cpu::seed::seed_particles(&scene);
    let velocities: Vec<Vec3> = positions.iter().map(|&x| taylor_green(x, l, 0.5)).collect();
    let mut sim = CpuSimulation::from_particles(&scene, positions, velocities).expect("valid");
    let dt = sim.cfl_dt();
    let dx = scene.domain.cell_size;
    assert!(1.0 * dt / (dx * dx) > 10.0, "νΔt/Δx² = {}", dt / (dx * dx));
    let mut last = sim.max_speed();
    for _ in 0..6 {
        let s = sim.advance_frame().expect("stable");
        assert!(
            s.max_speed <= last * (1.0 + 1e-6),
            "speed grew: {last} → {}",
            s.max_speed
        );
        assert!(s.viscosity_iterations > 0);
        last = s.max_speed;
    }

    // A block of honey dropped from 8 cells up onto the floor, with gravity.
    let mut scene = tank([0.16, 0.16, 0.04], 0.01, [0.16, 0.16, 0.04]);
    scene.fluid[0].min = [0.04, 0.08, 0.0];
    scene.fluid[0].max = [0.12, 0.14, 0.04];
    scene.physics.viscosity = 1.0;
    scene.time.fps = 30.0;
    let mut sim = CpuSimulation::new(&scene).expect("valid");
    let g = 9.81;
    for f in 1..=8u32 {
        let s = sim.advance_frame().expect("stable");
        let free_fall = g * f64::from(f) / 30.0;
        assert!(
            s.max_speed.is_finite() && s.max_speed <= 1.01 * free_fall + 1e-3,
            "frame {f}: {} m/s",
            s.max_speed
        );
    }
}

/// With ν = 0 the pass does nothing: the viscous code path is not taken and a scene that names the
/// wall condition runs bit-identically to one that does not.
#[test]
fn inviscid_runs_ignore_the_wall_condition() {
    let mut a = tank([0.16, 0.08, 0.04], 0.01, [0.06, 0.06, 0.04]);
    a.time.fps = 30.0;
    let mut b = a.clone();
    b.physics.viscous_walls = WallSlip::FreeSlip;
    let (mut sa, mut sb) = (
        CpuSimulation::new(&a).expect("valid"),
        CpuSimulation::new(&b).expect("valid"),
    );
    for _ in 0..2 {
        let (fa, fb) = (
            sa.advance_frame().expect("a"),
            sb.advance_frame().expect("b"),
        );
        assert_eq!(fa.viscosity_iterations, 0);
        assert_eq!(fb.viscosity_iterations, 0);
    }
    assert_eq!(sa.positions(), sb.positions());
    assert_eq!(sa.velocities(), sb.velocities());
}

/// `examples/scenes/viscous_drop.toml` at half the resolution for three frames: it loads, runs the
/// viscosity solve every substep, keeps every particle inside the box and stays finite.
#[test]
fn viscous_drop_example_runs_small() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples/scenes/viscous_drop.toml");
    let mut scene = surge_core::load_scene(&path, None).expect("the example scene is valid");
    assert!(scene.physics.viscosity > 0.0);
    scene.domain.cell_size *= 2.0;
    assert!(
        scene.validate(None).is_empty(),
        "{:?}",
        scene.validate(None)
    );
    let mut sim = CpuSimulation::new(&scene).expect("valid");
    let n = sim.positions().len();
    let ext = sim.grid().extent();
    for _ in 0..3 {
        let s = sim.advance_frame().expect("stable");
        assert!(s.viscosity_iterations >= u64::from(s.substeps), "{s:?}");
        assert_eq!(sim.positions().len(), n);
        for x in sim.positions() {
            assert!(x.is_finite() && x.cmpge(Vec3::ZERO).all(), "{x}");
            assert!(x.x <= ext[0] && x.y <= ext[1] && x.z <= ext[2], "{x}");
        }
        assert!(s.max_divergence.is_finite());
    }
}
