//! Per-pass times of the profiled frame: GPU timestamp queries where the device
//! has them, submission timing where it has not, and in every mode the same simulation as
//! `frame()`, to the bit.
//!
//! Each test makes its own device on the test adapter (lavapipe in CI, which offers
//! `TIMESTAMP_QUERY` and `TIMESTAMP_QUERY_INSIDE_ENCODERS`) with a chosen subset of the timestamp
//! features, so all three methods run here whatever the adapter prefers.
//!
//! Run: `cargo test --release -p surge-gpu --test gpu_timestamps -- --nocapture`.

use surge_core::FrameStats;
use surge_gpu::testing::{bits, small_dam_break, test_context};
use surge_gpu::timestamps::{PassTimer, PassTiming, TIMESTAMP_FEATURES};
use surge_gpu::{GPU_PASSES, GpuContext, GpuSimulation};

/// The figures of a frame that the simulation determines (not the timings).
fn outcome(s: &FrameStats) -> (u32, u32, u64, u64, u64, u64) {
    (
        s.frame,
        s.substeps,
        s.pressure_iterations,
        s.max_speed.to_bits(),
        s.max_divergence.to_bits(),
        s.pressure_residual.to_bits(),
    )
}

/// The test device with those of `features` the adapter offers, or `None` when GPU tests are
/// skipped.
fn context(features: wgpu::Features) -> Option<GpuContext> {
    let ctx = test_context()?;
    Some(
        ctx.with_features(features)
            .expect("a device with the timestamp features"),
    )
}

/// Two simulations of [`scene`] in lockstep: frame 1 with `frame()` on both, frame 2 with
/// `frame()` on one and `profile_frame()` on the other, frame 3 with `frame()` again (the profiled
/// frame must leave the state and the plan of the next frame as `frame()` does). Asserts the
/// particles and the statistics equal to the bit after frames 2 and 3, and the profile's contract:
/// a time for every pass of [`GPU_PASSES`], in order, each finite and ≥ 0, summing to no more than
/// the frame's wall time. Returns the profiled frame's statistics.
fn profiled_frame_matches_frame(ctx: &GpuContext) -> FrameStats {
    let (device, queue) = (&ctx.device, &ctx.queue);
    let scene = small_dam_break();
    let mut plain = GpuSimulation::new(device, queue, &scene).expect("plain simulation");
    let mut profiled = GpuSimulation::new(device, queue, &scene).expect("profiled simulation");
    let same = |a: &GpuSimulation, b: &GpuSimulation, when: &str| {
        let (xa, va) = a.read_particles(device, queue).expect("read");
        let (xb, vb) = b.read_particles(device, queue).expect("read");
        assert!(bits(&xa) == bits(&xb), "positions differ {when}");
        assert!(bits(&va) == bits(&vb), "velocities differ {when}");
    };
    plain.frame(device, queue, None).expect("frame 1");
    profiled.frame(device, queue, None).expect("frame 1");
    let expected = plain.frame(device, queue, None).expect("frame 2");
    let stats = profiled
        .profile_frame(device, queue)
        .expect("profiled frame 2");
    assert_eq!(outcome(&stats), outcome(&expected));
    assert!(stats.substeps >= 1);
    same(&plain, &profiled, "after the profiled frame");
    let next = plain.frame(device, queue, None).expect("frame 3");
    let after = profiled.frame(device, queue, None).expect("frame 3");
    assert_eq!(outcome(&after), outcome(&next));
    same(&plain, &profiled, "one frame after the profiled frame");

    let names: Vec<&str> = stats.pass_ms.iter().map(|(n, _)| *n).collect();
    assert_eq!(names, GPU_PASSES);
    for (name, ms) in &stats.pass_ms {
        assert!(ms.is_finite() && *ms >= 0.0, "{name}: {ms} ms");
    }
    let total: f64 = stats.pass_ms.iter().map(|(_, ms)| ms).sum();
    assert!(
        total <= stats.wall_ms,
        "passes {total} ms > frame wall time {} ms: {:?}",
        stats.wall_ms,
        stats.pass_ms
    );
    eprintln!(
        "{:?}: {} substeps, passes {total:.3} ms of {:.3} ms wall: {:?}",
        PassTiming::of(device),
        stats.substeps,
        stats.wall_ms,
        stats.pass_ms
    );
    stats
}

fn ms(stats: &FrameStats, pass: &str) -> f64 {
    stats
        .pass_ms
        .iter()
        .find(|(n, _)| *n == pass)
        .map(|(_, ms)| *ms)
        .unwrap_or_else(|| panic!("no pass {pass}"))
}

/// With both timestamp features every pass is bracketed by encoder timestamps; the passes that do
/// real work read more than 0.
#[test]
fn step_timestamps_give_the_frame_to_the_bit_and_time_every_pass() {
    let Some(ctx) = context(TIMESTAMP_FEATURES) else {
        return;
    };
    let offered = ctx.adapter.features();
    let timing = PassTiming::of(&ctx.device);
    let stats = profiled_frame_matches_frame(&ctx);
    if !offered.contains(TIMESTAMP_FEATURES) {
        // Not lavapipe: the method follows what the adapter gave.
        eprintln!("the adapter lacks {TIMESTAMP_FEATURES:?}: tested {timing:?} instead");
        assert_ne!(timing, PassTiming::StepTimestamps);
        return;
    }
    assert_eq!(timing, PassTiming::StepTimestamps);
    assert_eq!(timing.name(), "timestamp");
    for pass in ["advect", "bin", "p2g", "pressure", "g2p"] {
        assert!(ms(&stats, pass) > 0.0, "{pass}: {:?}", stats.pass_ms);
    }
}

/// With `TIMESTAMP_QUERY` alone each compute pass carries its own pair: passes made only of
/// copies (`save`, `report`) are not timed and read exactly 0, compute passes read more.
#[test]
fn compute_pass_timestamps_time_compute_passes_only() {
    let Some(ctx) = context(wgpu::Features::TIMESTAMP_QUERY) else {
        return;
    };
    let timing = PassTiming::of(&ctx.device);
    let stats = profiled_frame_matches_frame(&ctx);
    if !ctx
        .adapter
        .features()
        .contains(wgpu::Features::TIMESTAMP_QUERY)
    {
        eprintln!("the adapter lacks TIMESTAMP_QUERY: tested {timing:?} instead");
        assert_eq!(timing, PassTiming::Submission);
        return;
    }
    assert_eq!(timing, PassTiming::ComputePassTimestamps);
    assert_eq!(timing.name(), "timestamp");
    assert_eq!(ms(&stats, "save"), 0.0, "{:?}", stats.pass_ms);
    assert_eq!(ms(&stats, "report"), 0.0, "{:?}", stats.pass_ms);
    for pass in ["advect", "bin", "p2g", "pressure", "g2p"] {
        assert!(ms(&stats, pass) > 0.0, "{pass}: {:?}", stats.pass_ms);
    }
}

/// Without timestamp queries (an embedder's device that did not ask for them) the profiled frame
/// falls back to one submission per pass, with the same results.
#[test]
fn without_timestamp_queries_the_profile_times_submissions() {
    let Some(ctx) = context(wgpu::Features::empty()) else {
        return;
    };
    assert_eq!(PassTiming::of(&ctx.device), PassTiming::Submission);
    assert_eq!(PassTiming::Submission.name(), "submission");
    assert!(PassTimer::new(&ctx.device).is_none());
    let stats = profiled_frame_matches_frame(&ctx);
    // Every pass is a submission and a wait, so every pass takes time, copies included.
    for (name, ms) in &stats.pass_ms {
        assert!(*ms > 0.0, "{name}: {:?}", stats.pass_ms);
    }
}
