//! The non-blocking frame API (`GpuSimulation::submit_frame` / `poll_frame`): frames driven only by
//! non-waiting polls are the blocking `frame()`'s frames, bit for bit, whether they were recorded
//! ahead (while the frame before ran) or recorded again because that frame changed their plan.
//!
//! Run: `cargo test --release -p surge-gpu --test gpu_nonblocking -- --nocapture`.

use surge_core::{FrameStats, PressureSolver, Scene};
use surge_gpu::testing::{bits, small_dam_break, test_context};
use surge_gpu::{GpuError, GpuSimulation};

/// The small dam break (2688 particles) with `solver`: it accelerates, so its substep count changes
/// from frame to frame in the first frames.
fn scene(solver: PressureSolver) -> Scene {
    let mut s = small_dam_break();
    s.solver.pressure = solver;
    s
}

/// Everything of a frame's statistics but its wall time, as bits.
fn key(s: &FrameStats) -> String {
    let mut s = s.clone();
    s.wall_ms = 0.0;
    format!("{s:?}")
}

const FRAMES: usize = 10;

#[test]
fn polled_frames_are_the_blocking_frames() {
    let Some(ctx) = test_context() else { return };
    for solver in [PressureSolver::Mgpcg, PressureSolver::Pcg] {
        let scene = scene(solver);
        let mut blocking = GpuSimulation::new(&ctx.device, &ctx.queue, &scene).expect("scene");
        let want: Vec<FrameStats> = (0..FRAMES)
            .map(|_| {
                blocking
                    .frame(&ctx.device, &ctx.queue, None)
                    .expect("stable")
            })
            .collect();
        let (x_want, v_want) = blocking
            .read_particles(&ctx.device, &ctx.queue)
            .expect("readback");

        let mut sim = GpuSimulation::new(&ctx.device, &ctx.queue, &scene).expect("scene");
        let (mut requested, mut got) = (0, Vec::new());
        let mut empty_polls = 0u64;
        while got.len() < FRAMES {
            if requested < FRAMES && sim.submit_frame(&ctx.device, &ctx.queue).expect("submit") {
                requested += 1;
            }
            assert!(sim.frames_in_flight() <= 2);
            match sim.poll_frame(&ctx.device, &ctx.queue).expect("stable") {
                Some(s) => got.push(s),
                None => {
                    empty_polls += 1;
                    std::thread::sleep(std::time::Duration::from_micros(200));
                }
            }
        }
        assert_eq!(sim.frames_in_flight(), 0);
        eprintln!(
            "{solver:?}: {} frames recorded ahead, {} recorded again, {empty_polls} empty polls",
            sim.frames_recorded_ahead(),
            sim.rerecorded_frames()
        );
        for (k, (a, b)) in got.iter().zip(&want).enumerate() {
            assert_eq!(key(a), key(b), "{solver:?}: statistics of frame {}", k + 1);
        }
        let (x, v) = sim
            .read_particles(&ctx.device, &ctx.queue)
            .expect("readback");
        assert_eq!(bits(&x), bits(&x_want), "{solver:?}: positions");
        assert_eq!(bits(&v), bits(&v_want), "{solver:?}: velocities");
        // Both ways of submitting a frame were taken: frames after the first are recorded ahead
        // (the frame before was in flight when they were requested).
        assert!(
            sim.frames_recorded_ahead() + sim.rerecorded_frames() >= FRAMES as u32 - 2,
            "{solver:?}: frames were not recorded ahead"
        );
        assert!(
            sim.frames_recorded_ahead() > 0,
            "{solver:?}: no frame recorded ahead was used"
        );
    }
}

/// The blocking calls refuse to run while non-blocking frames are in flight, and `wait_frames`
/// collects them.
#[test]
fn blocking_calls_wait_for_the_frames_in_flight() {
    let Some(ctx) = test_context() else { return };
    let scene = scene(PressureSolver::Mgpcg);
    let mut sim = GpuSimulation::new(&ctx.device, &ctx.queue, &scene).expect("scene");
    assert!(sim.submit_frame(&ctx.device, &ctx.queue).expect("submit"));
    assert!(sim.submit_frame(&ctx.device, &ctx.queue).expect("submit"));
    assert!(
        !sim.submit_frame(&ctx.device, &ctx.queue).expect("submit"),
        "a third is refused"
    );
    assert_eq!(sim.frames_in_flight(), 2);
    match sim.frame(&ctx.device, &ctx.queue, None) {
        Err(GpuError::Unsupported(what)) => assert!(what.contains("in flight"), "{what}"),
        other => panic!("expected Unsupported, got {other:?}"),
    }
    let done = sim.wait_frames(&ctx.device, &ctx.queue).expect("stable");
    assert_eq!(done.iter().map(|s| s.frame).collect::<Vec<_>>(), [1, 2]);
    let third = sim.frame(&ctx.device, &ctx.queue, None).expect("stable");
    assert_eq!(third.frame, 3);
}
