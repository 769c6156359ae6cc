//! Unconverged solves are counted on the GPU as on the CPU: a substep whose
//! pressure or viscosity solve ended with its converged word 0 (iteration cap, recorded
//! iterations used up, stall, breakdown) counts in `pressure_unconverged` / `viscosity_unconverged`.
//!
//! Run: `cargo test --release -p surge-gpu --test gpu_unconverged`.

use surge_core::Scene;
use surge_core::reference::tank;
use surge_gpu::GpuSimulation;
use surge_gpu::testing::test_context;

/// A tiny viscous dam break (16×8×4 cells, the liquid in the corner), two frames at 30 fps.
fn tiny_viscous_dam_break() -> Scene {
    let mut scene = tank([0.16, 0.08, 0.04], 0.01, [0.06, 0.06, 0.04]);
    scene.physics.viscosity = 0.01;
    scene.time.fps = 30.0;
    scene.time.frames = 2;
    scene
}

#[test]
fn an_iteration_cap_of_two_leaves_every_substep_unconverged_and_defaults_count_nothing() {
    let Some(ctx) = test_context() else { return };
    let (device, queue) = (&ctx.device, &ctx.queue);

    let mut scene = tiny_viscous_dam_break();
    scene.solver.max_iterations = 2;
    scene.solver.tolerance = 1e-6;
    let mut sim = GpuSimulation::new(device, queue, &scene).expect("valid");
    assert_eq!(sim.initial_stats().pressure_unconverged, 0);
    for _ in 0..scene.time.frames {
        let s = sim.frame(device, queue, None).expect("stable");
        assert!(s.substeps > 0, "{s:?}");
        assert_eq!(s.pressure_unconverged, s.substeps, "{s:?}");
        assert_eq!(s.viscosity_unconverged, s.substeps, "{s:?}");
        assert!(s.pressure_iterations <= 2 * u64::from(s.substeps), "{s:?}");
        assert!(s.pressure_residual > scene.solver.tolerance, "{s:?}");
        assert!(s.viscosity_residual > scene.solver.tolerance, "{s:?}");
    }

    let scene = tiny_viscous_dam_break();
    let mut sim = GpuSimulation::new(device, queue, &scene).expect("valid");
    for _ in 0..scene.time.frames {
        let s = sim.frame(device, queue, None).expect("stable");
        assert_eq!(s.pressure_unconverged, 0, "{s:?}");
        assert_eq!(s.viscosity_unconverged, 0, "{s:?}");
        assert!(s.viscosity_iterations > 0, "{s:?}");
    }
}
