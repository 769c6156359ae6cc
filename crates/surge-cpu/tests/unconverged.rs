//! Unconverged solves are counted: `FrameStats::pressure_unconverged` and
//! `viscosity_unconverged` count the substeps of a frame whose solve stopped without meeting the
//! tolerance, and stay 0 when every solve converges.
//!
//! Run: `cargo test --release -p surge-cpu --test unconverged`.

use surge_core::reference::tank;
use surge_core::{PressureSolver, Scene};
use surge_cpu::CpuSimulation;

/// A small viscous dam break (16×8×4 cells, the liquid in the corner), three frames at 30 fps.
fn small_viscous_dam_break() -> Scene {
    let mut scene = tank([0.16, 0.08, 0.04], 0.01, [0.06, 0.06, 0.04]);
    scene.physics.viscosity = 0.01;
    scene.time.fps = 30.0;
    scene.time.frames = 3;
    scene
}

/// A cap of 2 iterations at a tolerance of 1e-9: no pressure or viscosity solve of any method can
/// converge, so every substep of every frame counts as unconverged, for both solves.
#[test]
fn an_iteration_cap_of_two_leaves_every_substep_unconverged() {
    for method in [
        PressureSolver::Auto,
        PressureSolver::Jacobi,
        PressureSolver::Rbgs,
        PressureSolver::Pcg,
        PressureSolver::Mgpcg,
    ] {
        let mut scene = small_viscous_dam_break();
        scene.solver.pressure = method;
        scene.solver.max_iterations = 2;
        scene.solver.tolerance = 1e-9;
        let mut sim = CpuSimulation::new(&scene).expect("valid scene");
        assert_eq!(sim.initial_stats().pressure_unconverged, 0);
        for _ in 0..scene.time.frames {
            let s = sim.advance_frame().expect("stable");
            assert!(s.substeps > 0, "{s:?}");
            assert_eq!(s.pressure_unconverged, s.substeps, "{method:?}: {s:?}");
            assert_eq!(s.viscosity_unconverged, s.substeps, "{method:?}: {s:?}");
            assert!(
                s.pressure_iterations <= 2 * u64::from(s.substeps),
                "{method:?}: {s:?}"
            );
            assert!(s.pressure_residual > scene.solver.tolerance, "{s:?}");
            assert!(s.viscosity_residual > scene.solver.tolerance, "{s:?}");
        }
    }
}

/// The default solver settings converge on the same scene: both counts stay 0, and the largest
/// residuals stay within the tolerance.
#[test]
fn default_solves_converge_and_count_nothing() {
    let scene = small_viscous_dam_break();
    let mut sim = CpuSimulation::new(&scene).expect("valid scene");
    for _ in 0..scene.time.frames {
        let s = sim.advance_frame().expect("stable");
        assert_eq!(s.pressure_unconverged, 0, "{s:?}");
        assert_eq!(s.viscosity_unconverged, 0, "{s:?}");
        assert!(s.viscosity_iterations > 0, "{s:?}");
        assert!(s.pressure_residual <= scene.solver.tolerance, "{s:?}");
        assert!(s.viscosity_residual <= scene.solver.tolerance, "{s:?}");
    }
}

/// One substep with the cap: the substep's own flags say what the frame counts.
#[test]
fn a_single_step_reports_its_unconverged_solves() {
    let mut scene = small_viscous_dam_break();
    scene.solver.max_iterations = 2;
    scene.solver.tolerance = 1e-9;
    let mut sim = CpuSimulation::new(&scene).expect("valid scene");
    let s = sim.step(1.0 / 120.0).expect("stable");
    assert!(s.pressure_unconverged && s.viscosity_unconverged, "{s:?}");

    let mut sim = CpuSimulation::new(&small_viscous_dam_break()).expect("valid scene");
    let s = sim.step(1.0 / 120.0).expect("stable");
    assert!(!s.pressure_unconverged && !s.viscosity_unconverged, "{s:?}");
}
