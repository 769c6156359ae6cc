//! Instability detection on both backends through the `surge` binary: a fault
//! injected with `SURGE_TEST_POISON=FRAME,SUBSTEP,PARTICLE[,SPEED]` (a NaN velocity, or a huge
//! finite one that only the runaway bound `10 · cfl · Δx / Δt` catches) stops the run with exit 1
//! in the substep it appears in, naming frame, substep and pass; the frames before are
//! byte-identical to an uninterrupted run's and the last checkpoint resumes the bake identically.

use std::process::Output;

use surge_io::checkpoint::list_checkpoints;

mod common;
use common::{
    TestDir, assert_same_frames, describe, gpu_skipped, small_dam_break, surge_env, write_scene,
};

/// The tiny scene: a small dam break (FLIP), 6 frames.
fn tiny() -> String {
    small_dam_break(6, "")
}

/// `surge ARGS --quiet` with the extra environment `env`.
fn surge(args: &[&str], env: &[(&str, &str)]) -> Output {
    surge_env(&[args, &["--quiet"]].concat(), env)
}

/// `surge run` of the tiny scene in `dir` for two frames on `backend` with `SURGE_TEST_POISON=fault`.
fn poisoned_two_frames(dir: &TestDir, backend: &str, fault: &str) -> Output {
    let s = write_scene(dir.path(), "s.toml", &tiny());
    let out = dir.0.join("out");
    surge(
        &[
            "run",
            s.to_str().expect("utf-8"),
            "--backend",
            backend,
            "--frames",
            "2",
            "--out",
            out.to_str().expect("utf-8"),
        ],
        &[("SURGE_TEST_POISON", fault)],
    )
}

/// Runs the uninterrupted bake and, for each fault, a poisoned one: exit 1 with `expect` in the
/// message, frames 0..=3 identical, frame 4 absent, checkpoint 2 kept and resumable to the
/// uninterrupted bake.
fn faults_are_caught(backend: &str, faults: &[(&str, &str)]) {
    let dir = TestDir::new("fault-test", backend);
    let s = write_scene(dir.path(), "s.toml", &tiny());
    let s = s.to_str().expect("utf-8");
    let common = ["--backend", backend, "--checkpoint-every", "2"];
    let reference = dir.0.join("ref");
    let r = reference.to_str().expect("utf-8");
    let o = surge(&[&["run", s, "--out", r][..], &common].concat(), &[]);
    assert!(o.status.success(), "{}", describe(&o));
    for (i, (fault, expect)) in faults.iter().enumerate() {
        let poisoned = dir.0.join(format!("fault{i}"));
        let p = poisoned.to_str().expect("utf-8");
        let o = surge(
            &[&["run", s, "--out", p][..], &common].concat(),
            &[("SURGE_TEST_POISON", fault)],
        );
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert_eq!(o.status.code(), Some(1), "{fault}: {}", describe(&o));
        assert!(err.contains(expect), "{backend} {fault}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        assert!(!poisoned.join("frame_000004.ply").exists(), "{fault}");
        assert_same_frames(&reference, &poisoned, 0..=3);
        let kept: Vec<u32> = list_checkpoints(&poisoned)
            .expect("list")
            .iter()
            .map(|c| c.0)
            .collect();
        assert_eq!(kept, [2], "{fault}: the last good checkpoint stays");
        let o = surge(
            &[&["run", s, "--out", p, "--resume"][..], &common].concat(),
            &[],
        );
        assert!(o.status.success(), "{}", describe(&o));
        assert_same_frames(&reference, &poisoned, 0..=6);
    }
}

const NAN_AT_4_1: (&str, &str) = (
    "4,1,17",
    "simulation unstable at frame 4, substep 1, after pass `g2p`: particle 17 has",
);
/// 10⁵ m/s is finite but far beyond the bound (~21 m/s for this scene's first substeps).
const RUNAWAY_AT_4_1: (&str, &str) = (
    "4,1,17,1e5",
    "simulation unstable at frame 4, substep 1, after pass `g2p`: particle 17 has",
);

#[test]
fn cpu_catches_a_runaway_speed_in_its_substep() {
    faults_are_caught("cpu", &[RUNAWAY_AT_4_1]);
    // The message says which bound was crossed.
    let dir = TestDir::new("fault-test", "cpu-msg");
    let o = poisoned_two_frames(&dir, "cpu", "2,0,5,1e5");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{}", describe(&o));
    assert!(
        err.contains("particle 5 has speed 1.0000e5 m/s, beyond the runaway bound"),
        "{err}"
    );
}

#[test]
fn gpu_catches_a_nan_and_a_runaway_speed_in_their_substep() {
    if gpu_skipped() {
        return;
    }
    faults_are_caught("gpu", &[NAN_AT_4_1, RUNAWAY_AT_4_1]);
}

#[test]
fn gpu_messages_name_what_was_seen() {
    if gpu_skipped() {
        return;
    }
    let dir = TestDir::new("fault-test", "gpu-msg");
    for (fault, expect) in [
        (
            "2,0,5",
            "frame 2, substep 0, after pass `g2p`: particle 5 has a NaN/Inf position or velocity",
        ),
        (
            "2,0,5,1e5",
            "frame 2, substep 0, after pass `g2p`: particle 5 has a speed (up to 1.0000e5 m/s) \
             beyond the runaway bound",
        ),
        // Frame 1 substep 2 exists: the first frame from rest takes several substeps.
        (
            "1,2,1000,-1e4",
            "frame 1, substep 2, after pass `g2p`: particle 1000 has a speed (up to 1.0000e4 m/s)",
        ),
    ] {
        let o = poisoned_two_frames(&dir, "gpu", fault);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{fault}: {}", describe(&o));
        assert!(err.contains(expect), "{fault}: {err}");
    }
}
