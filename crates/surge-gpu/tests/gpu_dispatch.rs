//! Dispatch accounting of the pressure solves (`surge_gpu::DispatchCounts`): with the solve's
//! kernels dispatched indirectly and switched off by the gates once it stops, the dispatches that
//! the GPU launches without work to do (idle) stay within a tenth of those recorded, on scenes whose
//! solves converge well inside the recorded iterations. Counts only, never times.

use surge_core::{PressureSolver, Scene};
use surge_gpu::GpuSimulation;
use surge_gpu::testing::test_context;

/// The dam break on a coarse grid (40×20×10 cells), with `method`.
fn small_dam_break(method: PressureSolver) -> Scene {
    let mut scene = Scene::dam_break();
    scene.domain.cell_size *= 2.0;
    scene.solver.pressure = method;
    scene
}

#[test]
fn idle_dispatches_are_at_most_a_tenth_of_those_recorded() {
    let Some(ctx) = test_context() else {
        eprintln!("no GPU adapter: skipped");
        return;
    };
    for method in [PressureSolver::Mgpcg, PressureSolver::Pcg] {
        let scene = small_dam_break(method);
        let mut sim = GpuSimulation::new(&ctx.device, &ctx.queue, &scene).expect("simulation");
        for frame in 1..=3 {
            let stats = sim.frame(&ctx.device, &ctx.queue, None).expect("frame");
            let d = sim.dispatch_counts();
            eprintln!(
                "{method:?} frame {frame}: {} substeps, {} pressure iterations, {d:?}, idle {}",
                stats.substeps,
                stats.pressure_iterations,
                d.idle()
            );
            assert_eq!(stats.pressure_unconverged, 0, "{method:?} frame {frame}");
            assert_eq!(d.substeps, stats.substeps, "{method:?} frame {frame}");
            assert!(
                d.recorded > 0 && d.working > 0,
                "{method:?} frame {frame}: {d:?}"
            );
            assert!(
                d.working + d.empty <= d.recorded,
                "{method:?} frame {frame}: {d:?}"
            );
            assert!(
                d.idle() * 10 <= d.recorded,
                "{method:?} frame {frame}: {} idle of {} recorded ({d:?})",
                d.idle(),
                d.recorded
            );
            // The recorded iterations leave a tail after convergence (twice the last frame's
            // largest count plus 16): it is empty, not idle.
            assert!(d.empty > 0, "{method:?} frame {frame}: {d:?}");
        }
    }
}
