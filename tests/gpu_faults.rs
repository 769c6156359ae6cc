//! Instability detection on both backends through the `surge` binary (issue 7 item 4): a fault
//! injected with `SURGE_TEST_POISON=FRAME,SUBSTEP,PARTICLE[,SPEED]` (a NaN velocity, or a huge
//! finite one that only the runaway bound `10 · cfl · Δx / Δt` catches) stops the run with exit 1
//! in the substep it appears in, naming frame, substep and pass; the frames before are
//! byte-identical to an uninterrupted run's and the last checkpoint resumes the bake identically.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicU32, Ordering};

use surge_io::checkpoint::list_checkpoints;

/// A scratch directory removed on drop.
struct TestDir(PathBuf);

impl TestDir {
    fn new(name: &str) -> Self {
        static NEXT: AtomicU32 = AtomicU32::new(0);
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let path = std::env::temp_dir().join(format!(
            "surge-fault-test-{}-{n}-{name}",
            std::process::id()
        ));
        let _ = fs::remove_dir_all(&path);
        fs::create_dir_all(&path).expect("create test directory");
        Self(path)
    }
}

impl Drop for TestDir {
    fn drop(&mut self) {
        let _ = fs::remove_dir_all(&self.0);
    }
}

/// 16 × 8 × 4 cells, 1152 particles, a small dam break (FLIP).
const TINY: &str = "\
[domain]
size = [0.16, 0.08, 0.04]
cell_size = 0.01
[time]
fps = 30
frames = 6
[[fluid]]
min = [0.0, 0.0, 0.0]
max = [0.06, 0.06, 0.04]
";

fn surge(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_surge"));
    c.args(args).arg("--quiet");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run the surge binary")
}

fn describe(o: &Output) -> String {
    format!(
        "status {:?}\n--- stdout\n{}\n--- stderr\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn gpu_skipped() -> bool {
    let skip = std::env::var("SURGE_SKIP_GPU_TESTS").is_ok_and(|v| v == "1");
    if skip {
        eprintln!("SURGE_SKIP_GPU_TESTS=1: skipping");
    }
    skip
}

fn assert_same_frames(a: &Path, b: &Path, frames: std::ops::RangeInclusive<u32>) {
    for f in frames {
        let name = format!("frame_{f:06}.ply");
        let (x, y) = (fs::read(a.join(&name)).ok(), fs::read(b.join(&name)).ok());
        assert!(x.is_some(), "{name} missing from the reference");
        assert!(x == y, "{name} differs from the uninterrupted run's");
    }
}

/// Runs the uninterrupted bake and, for each fault, a poisoned one: exit 1 with `expect` in the
/// message, frames 0..=3 identical, frame 4 absent, checkpoint 2 kept and resumable to the
/// uninterrupted bake.
fn faults_are_caught(backend: &str, faults: &[(&str, &str)]) {
    let dir = TestDir::new(backend);
    let s = dir.0.join("s.toml");
    fs::write(&s, TINY).expect("write scene");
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
    let dir = TestDir::new("cpu-msg");
    let s = dir.0.join("s.toml");
    fs::write(&s, TINY).expect("write scene");
    let out = dir.0.join("out");
    let o = surge(
        &[
            "run",
            s.to_str().expect("utf-8"),
            "--backend",
            "cpu",
            "--frames",
            "2",
            "--out",
            out.to_str().expect("utf-8"),
        ],
        &[("SURGE_TEST_POISON", "2,0,5,1e5")],
    );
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
    let dir = TestDir::new("gpu-msg");
    let s = dir.0.join("s.toml");
    fs::write(&s, TINY).expect("write scene");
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
        let out = dir.0.join("out");
        let o = surge(
            &[
                "run",
                s.to_str().expect("utf-8"),
                "--backend",
                "gpu",
                "--frames",
                "2",
                "--out",
                out.to_str().expect("utf-8"),
            ],
            &[("SURGE_TEST_POISON", fault)],
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{fault}: {}", describe(&o));
        assert!(err.contains(expect), "{fault}: {err}");
    }
}
