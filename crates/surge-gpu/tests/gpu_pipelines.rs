//! `surge_gpu::Pipelines` shared by several simulations on one device: simulations built on one
//! shared set give the same particles, to the bit, as simulations that compiled their own, with
//! different solver settings each (the settings live in each simulation's buffers, not in the
//! shared pipelines); the shared set is compiled once (an optional pass the first time a scene
//! needs it), and a second simulation, or resetting one the way the viewer does, compiles no
//! pipeline. One test in this file: the pipeline counter is process-wide.
//!
//! Run: `cargo test --release -p surge-gpu --test gpu_pipelines -- --nocapture`.

use std::sync::Arc;
use std::time::Instant;

use glam::Vec3;
use surge_core::{FluidBox, PressureSolver, Scene};
use surge_gpu::kernel::pipelines_created;
use surge_gpu::limits::PassSet;
use surge_gpu::testing::test_context;
use surge_gpu::{GpuSimulation, Pipelines};

/// A dam break on 16 × 8 × 4 cells of 2 cm, 960 particles, with `solver`.
fn tiny(solver: PressureSolver) -> Scene {
    let mut s = Scene::dam_break();
    s.domain.size = [0.32, 0.16, 0.08];
    s.domain.cell_size = 0.02;
    s.fluid = vec![FluidBox {
        min: [0.0; 3],
        max: [0.1, 0.12, 0.08],
    }];
    s.solver.pressure = solver;
    s
}

/// Positions then velocities, as bits.
fn bits((x, v): (Vec<Vec3>, Vec<Vec3>)) -> Vec<u32> {
    x.iter()
        .chain(&v)
        .flat_map(|p| p.to_array().map(f32::to_bits))
        .collect()
}

#[test]
fn shared_pipelines_give_the_same_frames_and_compile_nothing() {
    let Some(ctx) = test_context() else { return };
    let (device, queue) = (&ctx.device, &ctx.queue);
    let scenes = [tiny(PressureSolver::Mgpcg), tiny(PressureSolver::Pcg)];
    // The volume correction and the (default) ghost-fluid surface are optional passes: compiled
    // by the first scene that needs them.
    assert!(scenes.iter().all(|s| s.physics.volume_correction > 0.0));
    assert!(
        scenes
            .iter()
            .all(|s| s.solver.free_surface == surge_core::FreeSurface::GhostFluid)
    );
    let frames = 2;
    let run = |sims: &mut [GpuSimulation]| -> Vec<Vec<u32>> {
        // Interleaved, so that a setting one simulation wrote into shared state would reach the
        // other's frames.
        for _ in 0..frames {
            for sim in sims.iter_mut() {
                sim.frame(device, queue, None).expect("a frame");
            }
        }
        sims.iter()
            .map(|s| bits(s.read_particles(device, queue).expect("readback")))
            .collect()
    };

    let start = Instant::now();
    let before = pipelines_created();
    let mut separate: Vec<GpuSimulation> = scenes
        .iter()
        .map(|s| GpuSimulation::new(device, queue, s).expect("valid"))
        .collect();
    let separate_s = start.elapsed().as_secs_f64();
    let per_set = (pipelines_created() - before) / 2;
    assert!(per_set > 0);
    assert!(!Arc::ptr_eq(
        separate[0].pipelines(),
        separate[1].pipelines()
    ));
    let want = run(&mut separate);

    let start = Instant::now();
    let pipelines = Pipelines::new(device).expect("the device has what the step needs");
    assert_eq!(pipelines.compiled(), [PassSet::Step]);
    let first = GpuSimulation::with_pipelines(device, queue, &scenes[0], &pipelines);
    let first = first.expect("valid");
    assert_eq!(
        pipelines_created() - before,
        3 * per_set,
        "one set compiled, its volume correction and ghost fluid by the first scene that needs them"
    );
    assert_eq!(
        pipelines.compiled(),
        [
            PassSet::Step,
            PassSet::VolumeCorrection,
            PassSet::GhostFluid
        ]
    );
    let compiled = pipelines_created();
    let second = GpuSimulation::with_pipelines(device, queue, &scenes[1], &pipelines);
    let mut shared = [first, second.expect("valid")];
    assert_eq!(pipelines_created(), compiled, "the second compiles nothing");
    let shared_s = start.elapsed().as_secs_f64();
    for sim in &shared {
        assert!(Arc::ptr_eq(sim.pipelines(), &pipelines));
    }
    let got = run(&mut shared);
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        assert_eq!(g.len(), 2 * 960 * 3);
        assert!(g == w, "scene {i}: shared pipelines changed the particles");
    }
    assert_ne!(want[0], want[1], "the two solvers give different particles");

    // The viewer's reset: a fresh simulation of the scene on the pipelines of the one it replaces.
    let reset = GpuSimulation::with_pipelines(device, queue, &scenes[0], shared[0].pipelines())
        .expect("valid");
    assert_eq!(pipelines_created(), compiled, "a reset compiles nothing");
    assert_eq!(reset.frame_index(), 0);
    let mut reset = [reset];
    assert!(
        run(&mut reset)[0] == want[0],
        "the reset runs the same frames"
    );
    assert_eq!(pipelines_created(), compiled);
    eprintln!(
        "{per_set} pipelines a set; two simulations built in {separate_s:.2} s compiling their \
         own, in {shared_s:.2} s on one shared set"
    );
}
