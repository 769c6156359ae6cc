//! Checkpoints, `--resume`, `kill -9` and instability through the `surge` binary: a
//! resumed bake equals the uninterrupted one byte for byte, a killed bake leaves only complete
//! files, bad checkpoints are refused with exit 2, and a NaN stops the run with exit 1.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Output, Stdio};
use std::time::{Duration, Instant};

use surge_io::checkpoint::{decode_checkpoint, list_checkpoints};

mod common;
use common::{
    TestDir, assert_same_frames, describe, gpu_skipped, small_dam_break, surge_command, surge_env,
    write_scene,
};

/// 16 × 8 × 4 cells, 1152 particles, a small dam break of 3 frames with `solver` as its
/// `[solver]` table.
fn tiny(solver: &str) -> String {
    small_dam_break(3, &format!("[solver]\n{solver}\n"))
}

fn scene(dir: &Path, name: &str, solver: &str) -> PathBuf {
    write_scene(dir, name, &tiny(solver))
}

/// `surge ARGS --quiet` with the extra environment `env`.
fn surge(args: &[&str], env: &[(&str, &str)]) -> Output {
    surge_env(&[args, &["--quiet"]].concat(), env)
}

fn run_ok(args: &[&str]) {
    let o = surge(args, &[]);
    assert!(o.status.success(), "{args:?}: {}", describe(&o));
}

/// `stats.jsonl` without its wall-clock fields.
fn stats_without_clock(dir: &Path) -> Vec<String> {
    let text = fs::read_to_string(dir.join("stats.jsonl")).expect("stats.jsonl");
    text.lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).expect("a JSON row");
            let o = v.as_object_mut().expect("an object");
            o.remove("wall_ms");
            o.remove("pass_ms");
            v.to_string()
        })
        .collect()
}

/// Every frame file, stats row (minus wall clock) and checkpoint of `b` equals `a`'s.
fn assert_same_bake(a: &Path, b: &Path, frames: u32) {
    assert_same_frames(a, b, 0..=frames);
    assert_eq!(stats_without_clock(a), stats_without_clock(b));
    let names = |d: &Path| -> Vec<(u32, Vec<u8>)> {
        list_checkpoints(d)
            .expect("list")
            .into_iter()
            .map(|(f, p)| (f, fs::read(p).expect("read")))
            .collect()
    };
    assert_eq!(names(a), names(b), "checkpoints differ");
}

/// The bake of `scene` into `DIR/ref-TAG` uninterrupted for `frames` frames, and into
/// `DIR/res-TAG` stopped after frame `stop` and then resumed to `frames`, both with `--backend
/// backend --checkpoint-every 2 --keep keep`. Returns the two directories and the resumed run's
/// output (asserted successful).
fn bake_twice(
    dir: &Path,
    tag: &str,
    scene: &str,
    [backend, keep]: [&str; 2],
    [stop, frames]: [u32; 2],
) -> (PathBuf, PathBuf, Output) {
    let (reference, resumed) = (
        dir.join(format!("ref-{tag}")),
        dir.join(format!("res-{tag}")),
    );
    let (r, q) = (
        reference.to_str().expect("utf-8"),
        resumed.to_str().expect("utf-8"),
    );
    let common = [
        "--backend",
        backend,
        "--checkpoint-every",
        "2",
        "--keep",
        keep,
    ];
    let (stop, frames) = (stop.to_string(), frames.to_string());
    run_ok(
        &[
            &["run", scene, "--out", r, "--frames", &frames][..],
            &common,
        ]
        .concat(),
    );
    run_ok(&[&["run", scene, "--out", q, "--frames", &stop][..], &common].concat());
    let args = [
        &["run", scene, "--out", q, "--frames", &frames, "--resume"][..],
        &common,
    ]
    .concat();
    let o = surge(&args, &[]);
    assert!(o.status.success(), "{args:?}: {}", describe(&o));
    (reference, resumed, o)
}

#[test]
fn a_resumed_bake_equals_the_uninterrupted_one_on_the_cpu() {
    let dir = TestDir::new("ckpt-test", "identity");
    for (i, solver) in [
        "transfer = \"flip\"",
        "transfer = \"apic\"\nkernel = \"quadratic\"\npressure = \"mgpcg\"",
        "transfer = \"pic\"\npressure = \"jacobi\"\nmax_iterations = 50",
    ]
    .iter()
    .enumerate()
    {
        let s = scene(dir.path(), &format!("s{i}.toml"), solver);
        let s = s.to_str().expect("utf-8");
        // Stopped after frame 5 (its last checkpoint: frame 4), then resumed to 9; frame 5 is
        // written again.
        let (reference, resumed, o) =
            bake_twice(dir.path(), &i.to_string(), s, ["cpu", "3"], [5, 9]);
        assert!(
            String::from_utf8_lossy(&o.stderr).contains("from the checkpoint of frame 4"),
            "{}",
            describe(&o)
        );
        assert_same_bake(&reference, &resumed, 9);
    }
}

/// Every file under a final name is complete: frames parse, checkpoints verify, stats rows are
/// JSON; anything else is a hidden temporary.
fn assert_nothing_torn(dir: &Path) {
    for e in fs::read_dir(dir).expect("list") {
        let e = e.expect("entry");
        let name = e.file_name().to_string_lossy().into_owned();
        let path = e.path();
        if name.starts_with("frame_") {
            surge_io::read_ply(&path).unwrap_or_else(|err| panic!("torn frame {name}: {err}"));
        } else if name.starts_with("checkpoint_") {
            decode_checkpoint(&fs::read(&path).expect("read"))
                .unwrap_or_else(|err| panic!("torn checkpoint {name}: {err}"));
        } else if name == "stats.jsonl" {
            let text = fs::read_to_string(&path).expect("read");
            assert!(text.ends_with('\n') || text.is_empty(), "torn stats.jsonl");
            for l in text.lines() {
                serde_json::from_str::<serde_json::Value>(l).expect("a whole JSON row");
            }
        } else {
            assert!(
                name.starts_with('.') && name.ends_with(".tmp"),
                "unexpected file {name}"
            );
        }
    }
}

#[test]
fn a_bake_killed_at_random_moments_resumes_to_the_same_files() {
    let dir = TestDir::new("ckpt-test", "kill");
    let s = scene(dir.path(), "s.toml", "transfer = \"flip\"");
    let s = s.to_str().expect("utf-8");
    let (reference, killed) = (dir.path().join("ref"), dir.path().join("killed"));
    let (r, k) = (
        reference.to_str().expect("utf-8"),
        killed.to_str().expect("utf-8"),
    );
    let frames = "150";
    let common = [
        "--backend",
        "cpu",
        "--checkpoint-every",
        "3",
        "--frames",
        frames,
    ];
    let started = Instant::now();
    run_ok(&[&["run", s, "--out", r][..], &common].concat());
    // Kill times relative to the uninterrupted bake's duration T, so that the test does not depend
    // on the machine's speed: seeded (xorshift) in [2 %, 20 %] of T. The first three runs are then
    // killed for sure (each resumes having lost at most 40 % of T, and waits at most 20 %).
    let whole = started.elapsed().as_secs_f64();
    let mut rng = 0x2545_F491_4F6C_DD1Du64;
    let mut kills = 0;
    for round in 0..8 {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        let fraction = 0.02 + 0.18 * (rng % 1000) as f64 / 1000.0;
        let wait = Duration::from_secs_f64(whole * fraction);
        let mut args = vec!["run", s, "--out", k, "--quiet"];
        args.extend(common);
        if round > 0 {
            args.push("--resume");
        }
        let mut child = surge_command()
            .args(&args)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn surge");
        std::thread::sleep(wait);
        // SIGKILL on Unix: no chance to clean up.
        if child.try_wait().expect("poll").is_none() {
            child.kill().expect("kill -9");
            kills += 1;
        }
        child.wait().expect("reap");
        assert_nothing_torn(&killed);
    }
    eprintln!("{kills} of 8 runs killed mid-bake (bake {whole:.3} s)");
    assert!(kills >= 3, "only {kills} runs were killed mid-bake");
    run_ok(&[&["run", s, "--out", k, "--resume"][..], &common].concat());
    assert_nothing_torn(&killed);
    assert_same_bake(&reference, &killed, 150);
}

#[test]
fn corrupt_and_foreign_checkpoints_are_refused_with_exit_2() {
    let dir = TestDir::new("ckpt-test", "refuse");
    let s = scene(dir.path(), "s.toml", "transfer = \"flip\"");
    let s = s.to_str().expect("utf-8");
    let out = dir.path().join("out");
    let o = out.to_str().expect("utf-8");
    run_ok(&[
        "run",
        s,
        "--out",
        o,
        "--backend",
        "cpu",
        "--frames",
        "4",
        "--checkpoint-every",
        "4",
    ]);
    let ckpt = out.join("checkpoint_000004.surge");
    let good = fs::read(&ckpt).expect("checkpoint");

    // Another scene: gravity changed.
    let other = dir.path().join("other.toml");
    let text = tiny("transfer = \"flip\"") + "[physics]\ngravity = [0.0, -9.0, 0.0]\n";
    fs::write(&other, text).expect("write");
    let resume = |scene: &str| {
        surge(
            &[
                "run",
                scene,
                "--out",
                o,
                "--backend",
                "cpu",
                "--frames",
                "6",
                "--resume",
            ],
            &[],
        )
    };
    let r = resume(other.to_str().expect("utf-8"));
    let err = String::from_utf8_lossy(&r.stderr).into_owned();
    assert_eq!(r.status.code(), Some(2), "{}", describe(&r));
    assert!(
        err.contains("different scene") && err.contains("checkpoint_000004.surge"),
        "{err}"
    );

    // One flipped byte, then a truncation.
    for bad in [
        {
            let mut b = good.clone();
            b[good.len() / 2] ^= 1;
            b
        },
        good[..good.len() - 9].to_vec(),
        b"SURGECKP".to_vec(),
    ] {
        fs::write(&ckpt, &bad).expect("corrupt");
        let r = resume(s);
        let err = String::from_utf8_lossy(&r.stderr).into_owned();
        assert_eq!(r.status.code(), Some(2), "{}", describe(&r));
        assert!(
            err.contains("not a valid checkpoint") && err.contains("checkpoint_000004.surge"),
            "{err}"
        );
        assert!(!err.contains("panicked"), "{err}");
        // Nothing was half-loaded: no frame beyond 4 appeared.
        assert!(!out.join("frame_000005.ply").exists());
    }
    // Restored, the same checkpoint resumes.
    fs::write(&ckpt, &good).expect("restore");
    let r = resume(s);
    assert!(r.status.success(), "{}", describe(&r));
}

#[test]
fn a_nan_stops_the_run_in_its_substep_and_keeps_what_came_before() {
    let dir = TestDir::new("ckpt-test", "nan");
    let s = scene(dir.path(), "s.toml", "transfer = \"flip\"");
    let s = s.to_str().expect("utf-8");
    let (reference, poisoned) = (dir.path().join("ref"), dir.path().join("nan"));
    let (r, p) = (
        reference.to_str().expect("utf-8"),
        poisoned.to_str().expect("utf-8"),
    );
    let common = [
        "--backend",
        "cpu",
        "--checkpoint-every",
        "2",
        "--frames",
        "6",
    ];
    run_ok(&[&["run", s, "--out", r][..], &common].concat());
    let o = surge(
        &[&["run", s, "--out", p][..], &common].concat(),
        &[("SURGE_TEST_POISON", "4,1,17")],
    );
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(1), "{}", describe(&o));
    assert!(
        err.contains("frame 4, substep 1, after pass `g2p`: particle 17 has velocity [NaN"),
        "{err}"
    );
    assert!(!poisoned.join("frame_000004.ply").exists());
    for f in 0..=3 {
        let name = format!("frame_{f:06}.ply");
        assert_eq!(
            fs::read(reference.join(&name)).ok(),
            fs::read(poisoned.join(&name)).ok(),
            "{name}"
        );
    }
    // The last good checkpoint is intact: resuming from it finishes the bake identically.
    let frames: Vec<u32> = list_checkpoints(&poisoned)
        .expect("list")
        .iter()
        .map(|c| c.0)
        .collect();
    assert_eq!(frames, [2]);
    run_ok(&[&["run", s, "--out", p, "--resume"][..], &common].concat());
    assert_same_bake(&reference, &poisoned, 6);
}

#[test]
fn a_resumed_bake_equals_the_uninterrupted_one_on_the_gpu() {
    if gpu_skipped() {
        return;
    }
    let dir = TestDir::new("ckpt-test", "gpu");
    let s = scene(dir.path(), "s.toml", "transfer = \"apic\"");
    let s = s.to_str().expect("utf-8");
    let (reference, resumed, _) = bake_twice(dir.path(), "gpu", s, ["gpu", "2"], [3, 4]);
    let q = resumed.to_str().expect("utf-8");
    assert_same_bake(&reference, &resumed, 4);
    // A GPU checkpoint is refused by the CPU backend (byte identity holds per backend).
    let o = surge(
        &[
            "run",
            s,
            "--out",
            q,
            "--backend",
            "cpu",
            "--frames",
            "6",
            "--resume",
        ],
        &[],
    );
    assert_eq!(o.status.code(), Some(2), "{}", describe(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("same program and backend"));
}

/// Resume identity with every scene feature that changes the particle set or the grid: an
/// emitter, a sink and a moving obstacle (APIC, so the affine vectors of a growing particle list
/// are saved and restored too), on the CPU and the GPU backend.
#[test]
fn a_resumed_bake_with_emitters_sinks_and_obstacles_equals_the_uninterrupted_one() {
    let dir = TestDir::new("ckpt-test", "features");
    let extra = "\
[[emitter]]
min = [0.10, 0.05, 0.01]
max = [0.12, 0.07, 0.03]
velocity = [0.0, -0.5, 0.0]
[[sink]]
min = [0.0, 0.0, 0.0]
max = [0.03, 0.02, 0.04]
[[obstacle]]
shape = \"sphere\"
center = [0.09, 0.02, 0.02]
radius = 0.012
[[obstacle.keyframe]]
time = 0.0
position = [0.09, 0.02, 0.02]
[[obstacle.keyframe]]
time = 0.2
position = [0.12, 0.02, 0.02]
";
    // A declared capacity: the default one counts what the emitters can add over `time.frames`,
    // so the interrupted run below (`--frames 3`) would write its checkpoint with a smaller one.
    let solver = "transfer = \"apic\"\nmax_particles = 5000";
    let p = write_scene(dir.path(), "s.toml", &format!("{}{extra}", tiny(solver)));
    let s = p.to_str().expect("utf-8");
    let backends: &[&str] = if gpu_skipped() {
        &["cpu"]
    } else {
        &["cpu", "gpu"]
    };
    for backend in backends {
        let (reference, resumed, _) = bake_twice(dir.path(), backend, s, [backend, "2"], [3, 5]);
        assert_same_bake(&reference, &resumed, 5);
        // The bake did emit and remove particles.
        let rows = stats_without_clock(&reference);
        assert!(
            rows.iter()
                .any(|r| r.contains("\"particles_emitted\":")
                    && !r.contains("\"particles_emitted\":0,")),
            "{backend}: {rows:?}"
        );
    }
}
