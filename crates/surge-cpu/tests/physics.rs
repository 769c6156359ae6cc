//! Physics validation of the CPU solver against the reference solutions of
//! docs/NUMERICS.md, "Validation cases" (case 2 hydrostatic rest, 3 sloshing, 5 transfer damping)
//! and the correctness targets of docs/ARCHITECTURE.md, "Targets" (divergence after projection,
//! domain containment, determinism).

use glam::Vec3;
use surge_core::reference::{
    BoxMode, G, Sloshing, kinetic_energy, period_from_zero_crossings, tank as tank_scene,
};
use surge_core::{CellType, FreeSurface, Kernel, PressureSolver, Transfer};
use surge_cpu::CpuSimulation;

/// docs/NUMERICS.md, "Validation cases", case 2 with p = 0 at the centre of the first air cell (the
/// treatment this solver uses): the liquid stays at rest and the pressure in every fluid cell is
/// ρg(H − y) + ρgΔx/2.
fn hydrostatic_tank_stays_at_rest_for_one_second(
    transfer: Transfer,
    kernel: Kernel,
    pressure: PressureSolver,
) {
    let (dx, h) = (0.005, 0.06);
    let mut scene = tank_scene([0.12, 0.12, 0.03], dx, [0.12, h, 0.03]);
    scene.solver.free_surface = FreeSurface::CellCentre;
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
    // A loose bound would be 1e-3 m/s; docs/ARCHITECTURE.md, "Targets", asks for < 1e-5 m/s, which
    // this solver meets.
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

/// Runs `sim` (of `scene`, liquid `h` m deep) for `frames` frames and returns its largest
/// particle speed, m/s, and the range of δ = p/(ρg) − (H − y) over its fluid cells, m: the height
/// above H of the surface each cell's pressure implies.
fn rest_and_surface(
    sim: &mut CpuSimulation,
    scene: &surge_core::Scene,
    frames: u32,
    h: f64,
) -> (f64, f64, f64) {
    let mut worst_speed = 0.0f64;
    for _ in 0..frames {
        let stats = sim.advance_frame().expect("stable");
        worst_speed = worst_speed.max(stats.max_speed);
    }
    let grid = sim.grid();
    let (dx, rho_g) = (scene.domain.cell_size, scene.physics.density * G);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for c in 0..grid.cell_count() {
        if sim.field().cell_type[c] != CellType::Fluid {
            continue;
        }
        let y = (grid.cell_coords(c)[1] as f64 + 0.5) * dx;
        let delta = sim.field().pressure[c] / rho_g - (h - y);
        lo = lo.min(delta);
        hi = hi.max(delta);
    }
    (worst_speed, lo, hi)
}

/// Case 2 with the ghost-fluid surface (docs/NUMERICS.md, "The free surface boundary"), on the
/// sloshing tank at zero amplitude (32 cells across, 16 deep, particles on the 8-a-cell lattice):
/// p = 0 now sits at the level set's zero, which for the lattice lies 0.014Δx above the liquid's
/// top H (`ghost::tests`), so the pressure is ρg(H + δ − y) with |δ| < 0.1Δx instead of the
/// cell-centre condition's ρg(H − y) + ρgΔx/2, and the liquid stays at rest.
///
/// The scene's own seeding is [`hydrostatic_ghost_fluid_seeded`].
fn hydrostatic_ghost_fluid(pressure: PressureSolver) {
    let case = Sloshing::new(32, 0.0);
    let mut scene = case.scene.clone();
    scene.solver.pressure = pressure;
    scene.solver.free_surface = FreeSurface::GhostFluid;
    scene.time.fps = 30.0;
    let (dx, h) = (scene.domain.cell_size, case.depth);
    let velocities = vec![Vec3::ZERO; case.positions.len()];
    let mut sim =
        CpuSimulation::from_particles(&scene, case.positions.clone(), velocities).expect("valid");
    let (worst_speed, lo, hi) = rest_and_surface(&mut sim, &scene, 15, h);
    eprintln!(
        "hydrostatic ghost fluid {pressure:?}: max speed {worst_speed:.3e} m/s, δ in [{:.4}, {:.4}] Δx",
        lo / dx,
        hi / dx
    );
    // docs/ARCHITECTURE.md, "Targets" (< 1e-5 m/s), as the cell-centre tests above; measured
    // 3.5e-7 (PCG, as the cell-centre condition), 1.1e-6 m/s (MGPCG, RBGS: the solver's
    // tolerance of 1e-5 limits them), 6.6e-6 (Jacobi, which stops at its iteration cap).
    assert!(worst_speed < 1e-5, "spurious speed {worst_speed} m/s");
    // The solver's tolerance (1e-5 of ρgH) is far inside these bounds.
    assert!(
        lo > -0.1 * dx && hi < 0.1 * dx,
        "surface offset δ in [{lo}, {hi}] m, want within 0.1Δx"
    );
}

/// Case 2 with the ghost-fluid surface on the scene's own seeding (`surge_core::seed`, the tank of
/// [`hydrostatic_tank_stays_at_rest_for_one_second`], 1 s, PCG), which jitters the particles only
/// below the surface band: the level set's zero is the same in every column, so the liquid stays at
/// rest, and the pressure is ρg(H + δ − y) with one δ within 0.1Δx of 0. With
/// `solver.jitter_surface = true` the zero wanders from column to column and the liquid moves.
fn hydrostatic_ghost_fluid_seeded(h: f64, jitter_surface: bool) -> (f64, f64, f64) {
    let dx = 0.005;
    let mut scene = tank_scene([0.12, 0.12, 0.03], dx, [0.12, h, 0.03]);
    scene.solver.free_surface = FreeSurface::GhostFluid;
    scene.solver.jitter_surface = jitter_surface;
    scene.solver.pressure = PressureSolver::Pcg;
    scene.time.fps = 30.0;
    let mut sim = CpuSimulation::new(&scene).expect("valid scene");
    let (worst_speed, lo, hi) = rest_and_surface(&mut sim, &scene, 30, h);
    let (lo, hi) = (lo / dx, hi / dx);
    eprintln!(
        "seeded ghost-fluid tank H = {h} m, jitter_surface = {jitter_surface}: max speed {worst_speed:.3e} m/s, δ in [{lo:.4}, {hi:.4}] Δx"
    );
    (worst_speed, lo, hi)
}

#[test]
fn hydrostatic_rest_ghost_fluid_on_the_scene_seeding() {
    // The surface on a cell face (12 cells deep) and half-way through a cell.
    for h in [0.06, 0.0625] {
        let (speed, lo, hi) = hydrostatic_ghost_fluid_seeded(h, false);
        assert!(speed < 1e-6, "H = {h}: spurious speed {speed} m/s");
        assert!(lo > -0.1 && hi < 0.1, "H = {h}: δ in [{lo}, {hi}] Δx");
        // One surface: every fluid cell implies the same height (to the solver's tolerance).
        assert!(hi - lo < 1e-3, "H = {h}: δ spread {} Δx", hi - lo);
    }
    let (speed, _, _) = hydrostatic_ghost_fluid_seeded(0.06, true);
    assert!(
        speed > 1e-3,
        "a jittered surface should move the liquid: {speed} m/s"
    );
}

#[test]
fn hydrostatic_rest_ghost_fluid_pcg() {
    hydrostatic_ghost_fluid(PressureSolver::Pcg);
}

#[test]
fn hydrostatic_rest_ghost_fluid_mgpcg() {
    hydrostatic_ghost_fluid(PressureSolver::Mgpcg);
}

#[test]
fn hydrostatic_rest_ghost_fluid_rbgs_jacobi() {
    hydrostatic_ghost_fluid(PressureSolver::Rbgs);
    hydrostatic_ghost_fluid(PressureSolver::Jacobi);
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
fn hydrostatic_rest_flip_linear_mgpcg() {
    hydrostatic_tank_stays_at_rest_for_one_second(
        Transfer::Flip,
        Kernel::Linear,
        PressureSolver::Mgpcg,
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
/// particle count constant. With MGPCG, every solve (warm-started from the previous substep's
/// pressure) also takes at most 30 iterations (docs/ARCHITECTURE.md, "Targets").
fn dam_break_projection_is_divergence_free_and_particles_stay_inside(
    kernel: Kernel,
    transfer: Transfer,
    pressure: PressureSolver,
) {
    dam_break_with_surface(kernel, transfer, pressure, FreeSurface::CellCentre);
}

/// [`dam_break_projection_is_divergence_free_and_particles_stay_inside`] with the free-surface
/// condition `surface`.
fn dam_break_with_surface(
    kernel: Kernel,
    transfer: Transfer,
    pressure: PressureSolver,
    surface: FreeSurface,
) {
    let mut scene = tank_scene([0.4, 0.2, 0.1], 0.01, [0.1, 0.15, 0.1]);
    scene.solver.free_surface = surface;
    scene.solver.kernel = kernel;
    scene.solver.transfer = transfer;
    scene.solver.pressure = pressure;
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
        if pressure == PressureSolver::Mgpcg {
            assert!(
                s.pressure_iterations <= 30,
                "step {step}: {} MGPCG iterations",
                s.pressure_iterations
            );
        }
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
        PressureSolver::Pcg,
    );
}

#[test]
fn dam_break_divergence_and_containment_flip_linear_mgpcg() {
    dam_break_projection_is_divergence_free_and_particles_stay_inside(
        Kernel::Linear,
        Transfer::Flip,
        PressureSolver::Mgpcg,
    );
}

/// The ghost-fluid surface in a real flow: its projection leaves the divergence the ghost-fluid
/// system promises (the row of a surface cell is the divergence of the θ-scaled update), MGPCG on
/// the ghost-fluid matrix still converges within 30 iterations, and the splash stays inside.
#[test]
fn dam_break_divergence_and_containment_ghost_fluid_mgpcg() {
    dam_break_with_surface(
        Kernel::Linear,
        Transfer::Flip,
        PressureSolver::Mgpcg,
        FreeSurface::GhostFluid,
    );
}

#[test]
fn dam_break_divergence_and_containment_apic_quadratic() {
    dam_break_projection_is_divergence_free_and_particles_stay_inside(
        Kernel::Quadratic,
        Transfer::Apic,
        PressureSolver::Pcg,
    );
}

/// docs/NUMERICS.md, "Validation cases", case 3: the first sloshing mode of a 0.1 m tank filled
/// 0.05 m deep. A small-amplitude surface η = a cos(kx) released from rest oscillates with the
/// linear-theory period T = 2π/√(g k tanh(k h)) = 0.37372 s (third-order theory at a = 0.005:
/// 0.37462 s); the centre of mass x oscillates with it.
#[test]
fn sloshing_first_mode_period_matches_linear_theory() {
    // The free surface is first order (p = 0 at the centre of the first air cell), so the restoring
    // force of a wave is resolved only as particles cross cells: the period error grows as the
    // amplitude shrinks in cells (measured: a = 1 cell 25 %, 2.4 cells 4.3 %, 4.8 cells 1.9 %).
    // a = 0.005 m (a/h = 0.1, the small-amplitude case of docs/NUMERICS.md, "Validation cases") on
    // 96 cells is 4.8 cells.
    let case = Sloshing::new(96, 0.005);
    let velocities = vec![Vec3::ZERO; case.positions.len()];
    let mut sim = CpuSimulation::from_particles(&case.scene, case.positions.clone(), velocities)
        .expect("valid");
    let mut samples = vec![(0.0, case.signal(sim.positions()))];
    while sim.time() < 0.85 {
        sim.advance_frame().expect("stable");
        samples.push((sim.time(), case.signal(sim.positions())));
    }
    let period = period_from_zero_crossings(&samples).expect("at least four zero crossings");
    let theory = case.linear_period();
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

/// The sloshing case of [`sloshing_first_mode_period_matches_linear_theory`] at `amplitude_cells`
/// cells of amplitude (96 cells across) with the free-surface condition `surface` and volume
/// correction `kappa`: (measured period, `None` with fewer than four zero crossings in 0.85 s;
/// linear theory), s.
fn sloshing_period(amplitude_cells: f64, surface: FreeSurface, kappa: f64) -> (Option<f64>, f64) {
    let mut case = Sloshing::new(96, amplitude_cells * 0.1 / 96.0);
    case.scene.solver.free_surface = surface;
    case.scene.physics.volume_correction = kappa;
    let velocities = vec![Vec3::ZERO; case.positions.len()];
    let mut sim = CpuSimulation::from_particles(&case.scene, case.positions.clone(), velocities)
        .expect("valid");
    let mut samples = vec![(0.0, case.signal(sim.positions()))];
    while sim.time() < 0.85 {
        sim.advance_frame().expect("stable");
        samples.push((sim.time(), case.signal(sim.positions())));
    }
    (period_from_zero_crossings(&samples), case.linear_period())
}

/// The ghost-fluid surface (docs/NUMERICS.md, "The free surface boundary") puts the sloshing
/// period within 2 % of linear theory at 2.4 cells of amplitude (measured +0.44 %; the cell-centre
/// condition +1.58 %, and +6.4 % at one cell). Without the volume correction, which here changes
/// little (default κ = 0.01: ghost fluid +0.34 %); the one-sided correction of before shortened
/// the period of either condition by some 2.8 % (ghost fluid −2.33 % here), as it inflated the
/// liquid (issue 18 item 3, docs/NUMERICS.md, "Volume correction"). The sweep over 1, 2.4 and
/// 4.8 cells, both conditions and both κ, is `sloshing_amplitude_sweep`.
#[test]
fn ghost_fluid_sloshing_period_within_two_percent_at_small_amplitude() {
    let (period, theory) = sloshing_period(2.4, FreeSurface::GhostFluid, 0.0);
    let period = period.expect("at least four zero crossings");
    let err = (period - theory).abs() / theory;
    eprintln!(
        "ghost fluid, 2.4 cells: period {period:.5} s, theory {theory:.5} s, error {:.2} %",
        err * 100.0
    );
    assert!(
        err < 0.02,
        "period {period} s vs {theory} s ({:.2} %)",
        err * 100.0
    );
}

/// The period error at 1, 2.4 and 4.8 cells of amplitude with both free-surface conditions, with
/// and without the volume correction: the table of docs/NUMERICS.md, "The free surface boundary".
/// Twelve 0.85 s runs (about 80 s), so not in CI: `cargo test --workspace --release --locked -p
/// surge-cpu --test physics sloshing_amplitude_sweep -- --ignored --nocapture`. Asserts the goal of
/// the ghost-fluid surface without the volume correction (within 2 % at each amplitude).
#[test]
#[ignore = "twelve sloshing runs; run by hand (see the doc comment)"]
fn sloshing_amplitude_sweep() {
    let mut worst = 0.0f64;
    for kappa in [0.0, surge_core::DEFAULT_VOLUME_CORRECTION] {
        for surface in [FreeSurface::CellCentre, FreeSurface::GhostFluid] {
            for cells in [1.0, 2.4, 4.8] {
                let (period, theory) = sloshing_period(cells, surface, kappa);
                let name = surface.name();
                let Some(period) = period else {
                    eprintln!(
                        "κ {kappa} {name:>11} a = {cells} cells: fewer than four zero crossings"
                    );
                    assert_eq!(
                        surface,
                        FreeSurface::CellCentre,
                        "ghost fluid must oscillate"
                    );
                    continue;
                };
                let err = (period - theory) / theory;
                eprintln!(
                    "κ {kappa} {name:>11} a = {cells} cells: period {period:.5} s, theory {theory:.5} s, error {:+.2} %",
                    err * 100.0
                );
                if surface == FreeSurface::GhostFluid && kappa == 0.0 {
                    worst = worst.max(err.abs());
                }
            }
        }
    }
    assert!(
        worst < 0.02,
        "ghost fluid: worst period error {:.2} %",
        worst * 100.0
    );
}

/// Runs the docs/NUMERICS.md, "Validation cases", case 5 box mode ([`BoxMode`]) for its 100 steps
/// and returns the kinetic energy left.
fn box_mode_energy_left(transfer: Transfer, flip_ratio: f64) -> f64 {
    let case = BoxMode::new();
    let mut scene = case.scene.clone();
    scene.solver.transfer = transfer;
    scene.solver.flip_ratio = flip_ratio;
    let positions = surge_cpu::seed::seed_particles(&scene);
    let velocities: Vec<Vec3> = positions.iter().map(|&x| case.velocity(x)).collect();
    let e0 = kinetic_energy(&velocities);
    let mut sim = CpuSimulation::from_particles(&scene, positions, velocities).expect("valid");
    for _ in 0..BoxMode::STEPS {
        sim.step(case.dt).expect("stable");
    }
    kinetic_energy(sim.velocities()) / e0
}

/// docs/NUMERICS.md, "Validation cases", case 5: pure PIC loses energy at the rate of the sinc⁴
/// filter of one linear round trip per step (0.526 left after 100 steps), FLIP 0.97 and APIC lose
/// far less.
#[test]
fn transfer_damping_matches_prediction() {
    let pic = box_mode_energy_left(Transfer::Pic, 0.0);
    let flip = box_mode_energy_left(Transfer::Flip, 0.97);
    let apic = box_mode_energy_left(Transfer::Apic, 0.0);
    eprintln!("energy left after 100 steps: PIC {pic:.4}, FLIP 0.97 {flip:.4}, APIC {apic:.4}");
    BoxMode::check(pic, flip, apic).unwrap_or_else(|e| panic!("{e}"));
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
