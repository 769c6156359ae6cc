//! Physics validation of the CPU solver against the reference solutions of
//! `shared/validation/REFERENCE.md` (§2 hydrostatic rest, §3 sloshing, §5 transfer damping) and the
//! correctness targets of DESIGN.md §5 (divergence after projection, domain containment, determinism).

use glam::Vec3;
use surge_core::{CellType, FluidBox, Kernel, PressureSolver, Scene, Transfer};
use surge_cpu::CpuSimulation;

const G: f64 = 9.81;

fn tank_scene(size: [f64; 3], dx: f64, fluid_max: [f64; 3]) -> Scene {
    let mut s = Scene::dam_break();
    s.domain.size = size;
    s.domain.cell_size = dx;
    s.fluid = vec![FluidBox {
        min: [0.0; 3],
        max: fluid_max,
    }];
    s
}

/// REFERENCE.md §2 with p = 0 at the centre of the first air cell (the treatment this solver uses):
/// the liquid stays at rest and the pressure in every fluid cell is ρg(H − y) + ρgΔx/2.
fn hydrostatic_tank_stays_at_rest_for_one_second(
    transfer: Transfer,
    kernel: Kernel,
    pressure: PressureSolver,
) {
    let (dx, h) = (0.005, 0.06);
    let mut scene = tank_scene([0.12, 0.12, 0.03], dx, [0.12, h, 0.03]);
    scene.solver.transfer = transfer;
    scene.solver.kernel = kernel;
    scene.solver.pressure = pressure;
    scene.time.fps = 30.0;
    scene.time.frames = 30;
    let mut sim = CpuSimulation::new(&scene).expect("valid scene");
    let n0 = sim.positions().len();
    assert_eq!(n0, 24 * 12 * 6 * 8);
    let mut worst_speed = 0.0f64;
    for _ in 0..30 {
        let stats = sim.advance_frame().expect("stable");
        worst_speed = worst_speed.max(stats.max_speed);
        assert_eq!(sim.positions().len(), n0, "particle count changed");
    }
    assert!((sim.time() - 1.0).abs() < 1e-12, "time {}", sim.time());
    // The issue asks for < 1e-3 m/s; DESIGN.md §5 targets < 1e-5 m/s, which this solver meets.
    assert!(worst_speed < 1e-5, "spurious speed {worst_speed} m/s");

    let grid = sim.grid();
    let rho_g = scene.physics.density * G;
    let mut worst = 0.0f64;
    let mut fluid = 0;
    for c in 0..grid.cell_count() {
        if sim.field().cell_type[c] != CellType::Fluid {
            continue;
        }
        fluid += 1;
        let [_, j, _] = grid.cell_coords(c);
        let y = (j as f64 + 0.5) * dx;
        let expected = rho_g * (h - y) + rho_g * dx / 2.0;
        worst = worst.max((sim.field().pressure[c] - expected).abs());
    }
    assert_eq!(
        fluid,
        24 * 12 * 6,
        "the liquid should fill exactly its initial cells"
    );
    // Relative to the bottom pressure ρgH: the solver stops at relative residual 1e-5.
    assert!(
        worst < 1e-3 * rho_g * h,
        "pressure error {worst} Pa (ρgH = {} Pa)",
        rho_g * h
    );
    eprintln!(
        "hydrostatic {transfer:?} {kernel:?} {pressure:?}: max speed {worst_speed:.3e} m/s, pressure error {worst:.3e} Pa"
    );
}

#[test]
fn hydrostatic_rest_flip_linear_pcg() {
    hydrostatic_tank_stays_at_rest_for_one_second(
        Transfer::Flip,
        Kernel::Linear,
        PressureSolver::Pcg,
    );
}

#[test]
fn hydrostatic_rest_apic_quadratic_pcg() {
    hydrostatic_tank_stays_at_rest_for_one_second(
        Transfer::Apic,
        Kernel::Quadratic,
        PressureSolver::Pcg,
    );
}

#[test]
fn hydrostatic_rest_pic_quadratic_rbgs() {
    hydrostatic_tank_stays_at_rest_for_one_second(
        Transfer::Pic,
        Kernel::Quadratic,
        PressureSolver::Rbgs,
    );
}

/// Every substep of a dam break: divergence after projection within the solver tolerance of the
/// divergence before it (plus f32 round-off of the face update), no particle outside the domain,
/// particle count constant.
fn dam_break_projection_is_divergence_free_and_particles_stay_inside(
    kernel: Kernel,
    transfer: Transfer,
) {
    let mut scene = tank_scene([0.4, 0.2, 0.1], 0.01, [0.1, 0.15, 0.1]);
    scene.solver.kernel = kernel;
    scene.solver.transfer = transfer;
    scene.time.fps = 30.0;
    let mut sim = CpuSimulation::new(&scene).expect("valid scene");
    let n0 = sim.positions().len();
    let ext = sim.grid().extent();
    for step in 0..60 {
        let dt = sim.cfl_dt().min(1.0 / 60.0);
        let s = sim.step(dt).expect("stable");
        assert!(
            s.pressure_residual <= scene.solver.tolerance,
            "step {step}: residual {}",
            s.pressure_residual
        );
        let max_u = sim
            .velocities()
            .iter()
            .map(|v| v.abs().max_element())
            .fold(0.0f32, f32::max);
        let roundoff = 8.0 * f64::from(f32::EPSILON) * f64::from(max_u.max(1.0)) / 0.01;
        let bound = scene.solver.tolerance * s.divergence_before + roundoff;
        assert!(
            s.max_divergence <= bound,
            "step {step}: divergence {} > {bound} (before: {})",
            s.max_divergence,
            s.divergence_before
        );
        assert_eq!(sim.positions().len(), n0);
        for (p, x) in sim.positions().iter().enumerate() {
            assert!(
                (0..3).all(|a| x[a] > 0.0 && x[a] < ext[a]),
                "step {step}: particle {p} at {x} outside the domain"
            );
        }
    }
    // The front has moved: the test exercised a real flow, not a resting state.
    let front = sim.positions().iter().map(|x| x.x).fold(0.0f32, f32::max);
    assert!(front > 0.2, "front only reached {front} m");
}

#[test]
fn dam_break_divergence_and_containment_flip_linear() {
    dam_break_projection_is_divergence_free_and_particles_stay_inside(
        Kernel::Linear,
        Transfer::Flip,
    );
}

#[test]
fn dam_break_divergence_and_containment_apic_quadratic() {
    dam_break_projection_is_divergence_free_and_particles_stay_inside(
        Kernel::Quadratic,
        Transfer::Apic,
    );
}

/// Centre of mass x of the liquid.
fn com_x(positions: &[Vec3]) -> f64 {
    positions.iter().map(|x| f64::from(x.x)).sum::<f64>() / positions.len() as f64
}

/// REFERENCE.md §3: the first sloshing mode of a 0.1 m tank filled 0.05 m deep. A small-amplitude
/// surface η = a cos(kx) released from rest oscillates with the linear-theory period
/// T = 2π/√(g k tanh(k h)) = 0.37372 s (third-order theory at a = 0.005: 0.37462 s); the centre of
/// mass x oscillates with it.
#[test]
fn sloshing_first_mode_period_matches_linear_theory() {
    // The free surface is first order (p = 0 at the centre of the first air cell), so the restoring
    // force of a wave is resolved only as particles cross cells: the period error grows as the
    // amplitude shrinks in cells (measured: a = 1 cell 25 %, 2.4 cells 4.3 %, 4.8 cells 1.9 %).
    // a = 0.005 m (a/h = 0.1, REFERENCE.md's small-amplitude case) on 96 cells is 4.8 cells.
    let (l, h, a) = (0.1f64, 0.05f64, 0.005f64);
    let n = 96;
    let dx = l / n as f64;
    let mut scene = tank_scene([l, 0.075, 2.0 * dx], dx, [l, h, 2.0 * dx]);
    scene.time.fps = 400.0;
    let k = std::f64::consts::PI / l;
    let mut positions = Vec::new();
    let [nx, ny, nz] = scene.cells();
    for kz in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                for s in 0..8 {
                    let sub = [s % 2, (s / 2) % 2, s / 4];
                    let p = [i, j, kz].map(|c| c as f64);
                    let x = (p[0] + 0.25 + 0.5 * sub[0] as f64) * dx;
                    let y = (p[1] + 0.25 + 0.5 * sub[1] as f64) * dx;
                    let z = (p[2] + 0.25 + 0.5 * sub[2] as f64) * dx;
                    if y < h + a * (k * x).cos() {
                        positions.push(Vec3::new(x as f32, y as f32, z as f32));
                    }
                }
            }
        }
    }
    let velocities = vec![Vec3::ZERO; positions.len()];
    let mut sim = CpuSimulation::from_particles(&scene, positions, velocities).expect("valid");
    let mean = l / 2.0;
    let mut samples = vec![(0.0, com_x(sim.positions()) - mean)];
    while sim.time() < 0.85 {
        sim.advance_frame().expect("stable");
        samples.push((sim.time(), com_x(sim.positions()) - mean));
    }
    // Downward zero crossings and upward ones alternate every half period.
    let mut crossings = Vec::new();
    for w in samples.windows(2) {
        let ((t0, x0), (t1, x1)) = (w[0], w[1]);
        if x0 != 0.0 && x0.signum() != x1.signum() {
            crossings.push(t0 + (t1 - t0) * x0 / (x0 - x1));
        }
    }
    assert!(crossings.len() >= 4, "too few crossings: {crossings:?}");
    let half_periods = (crossings.len() - 1) as f64;
    let period = 2.0 * (crossings[crossings.len() - 1] - crossings[0]) / half_periods;
    let theory = 2.0 * std::f64::consts::PI / (G * k * (k * h).tanh()).sqrt();
    assert!((theory - 0.37372).abs() < 1e-4);
    let err = (period - theory).abs() / theory;
    eprintln!(
        "sloshing: period {period:.5} s, theory {theory:.5} s, error {:.2} %",
        err * 100.0
    );
    assert!(
        err < 0.03,
        "period {period} s vs {theory} s ({:.2} %)",
        err * 100.0
    );
}

/// Kinetic energy of the particles, per unit mass.
fn kinetic_energy(v: &[Vec3]) -> f64 {
    v.iter().map(|v| 0.5 * f64::from(v.length_squared())).sum()
}

/// Runs 100 steps of the 2D box mode u = sin(kx)cos(ky), v = −cos(kx)sin(ky), k = π/L, on 32×32 cells
/// (one cell deep) without gravity, and returns the kinetic energy left.
fn box_mode_energy_left(transfer: Transfer, flip_ratio: f64) -> f64 {
    let n = 32;
    let l = 1.0;
    let dx = l / n as f64;
    let mut scene = tank_scene([l, l, dx], dx, [l, l, dx]);
    scene.physics.gravity = [0.0; 3];
    scene.solver.transfer = transfer;
    scene.solver.flip_ratio = flip_ratio;
    scene.solver.tolerance = 1e-8;
    let positions = surge_cpu::seed::seed_particles(&scene);
    let k = std::f32::consts::PI / l as f32;
    let u = 0.01f32;
    let velocities: Vec<Vec3> = positions
        .iter()
        .map(|x| {
            Vec3::new(
                u * (k * x.x).sin() * (k * x.y).cos(),
                -u * (k * x.x).cos() * (k * x.y).sin(),
                0.0,
            )
        })
        .collect();
    let e0 = kinetic_energy(&velocities);
    let mut sim = CpuSimulation::from_particles(&scene, positions, velocities).expect("valid");
    // 0.1 cell of motion per step at the peak speed.
    let dt = 0.1 * dx / f64::from(u);
    for _ in 0..100 {
        sim.step(dt).expect("stable");
    }
    kinetic_energy(sim.velocities()) / e0
}

/// REFERENCE.md §5: pure PIC loses energy at the rate of the sinc⁴ filter of one linear round trip
/// per step (0.526 left after 100 steps), FLIP 0.97 and APIC lose far less.
#[test]
fn transfer_damping_matches_prediction() {
    let pic = box_mode_energy_left(Transfer::Pic, 0.0);
    let flip = box_mode_energy_left(Transfer::Flip, 0.97);
    let apic = box_mode_energy_left(Transfer::Apic, 0.0);
    eprintln!("energy left after 100 steps: PIC {pic:.4}, FLIP 0.97 {flip:.4}, APIC {apic:.4}");
    let predicted: f64 = 0.526;
    // The rate: ln(E/E0) over 100 steps, within 10 %.
    let rate_err = (pic.ln() / predicted.ln() - 1.0).abs();
    assert!(
        rate_err < 0.10,
        "PIC kept {pic}, predicted {predicted} (rate off by {:.1} %)",
        rate_err * 100.0
    );
    assert!(
        1.0 - flip < 0.2 * (1.0 - pic),
        "FLIP kept only {flip} (PIC {pic})"
    );
    assert!(flip > 0.95 && flip < 1.0 + 1e-3, "FLIP energy {flip}");
    assert!(
        1.0 - apic < 0.2 * (1.0 - pic),
        "APIC kept only {apic} (PIC {pic})"
    );
}

/// Determinism: the same scene on one and on two rayon threads gives bit-identical particles.
#[test]
fn results_do_not_depend_on_thread_count() {
    let scene = tank_scene([0.32, 0.16, 0.08], 0.01, [0.1, 0.12, 0.08]);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        pool.install(|| {
            let mut sim = CpuSimulation::new(&scene).expect("valid");
            for _ in 0..5 {
                sim.advance_frame().expect("stable");
            }
            let bits = |v: &[Vec3]| {
                v.iter()
                    .flat_map(|x| x.to_array().map(f32::to_bits))
                    .collect::<Vec<_>>()
            };
            (bits(sim.positions()), bits(sim.velocities()))
        })
    };
    let one = run(1);
    assert!(one == run(2), "1 vs 2 threads differ");
    assert!(one == run(2), "two runs on 2 threads differ");
}

/// A run whose CFL limit asks for absurdly many substeps stops with an error naming frame and pass,
/// instead of grinding on.
#[test]
fn runaway_time_step_is_reported_as_unstable() {
    let mut scene = tank_scene([0.16, 0.08, 0.04], 0.01, [0.08, 0.04, 0.04]);
    scene.physics.gravity = [0.0, -1e30, 0.0];
    let mut sim = CpuSimulation::new(&scene).expect("valid scene");
    let err = sim.advance_frame().expect_err("must stop");
    let msg = err.to_string();
    assert!(msg.contains("frame 1") && msg.contains("cfl"), "{msg}");
}
