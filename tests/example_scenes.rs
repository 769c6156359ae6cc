//! The shipped example scenes (`examples/scenes/*.toml`): every one passes `surge check`, and the
//! sphere-splash and rotating-paddle scenes run a few frames on the CPU backend, and at half
//! resolution on both backends (the GPU on lavapipe in CI, where the full 40³ grids take about two
//! seconds a substep), with finite stats and no particle in a solid.

use std::fs;
use std::path::{Path, PathBuf};

mod common;
use common::{TestDir, describe, gpu_skipped, surge, write_scene};

/// Every scene file shipped in `examples/scenes/` validates (exit 0, "ok").
#[test]
fn every_example_scene_checks() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/scenes");
    let mut scenes: Vec<PathBuf> = fs::read_dir(&dir)
        .expect("examples/scenes")
        .map(|e| e.expect("directory entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    scenes.sort();
    let names: Vec<String> = scenes
        .iter()
        .map(|p| p.file_name().expect("name").to_string_lossy().into_owned())
        .collect();
    for expected in [
        "sphere_splash.toml",
        "rotating_paddle.toml",
        "faucet.toml",
        "tap.toml",
    ] {
        assert!(names.iter().any(|n| n == expected), "{names:?}");
    }
    for scene in &scenes {
        let o = surge(&["check", scene.to_str().expect("utf-8 path")]);
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}: {}",
            scene.display(),
            describe(&o)
        );
        assert!(
            String::from_utf8_lossy(&o.stdout).contains(": ok ("),
            "{}: {}",
            scene.display(),
            describe(&o)
        );
    }
}

/// Runs `scene` for 2 frames on `backend` and returns its stats rows, checked: exit 0, one row per
/// frame, every number finite, `particles_in_solid` = 0, each frame's vertex count equal to its
/// row's `particles`.
fn run_two_frames(dir: &TestDir, scene: &str, backend: &str, out: &str) -> Vec<serde_json::Value> {
    let out = dir.0.join(out);
    let o = surge(&[
        "run",
        scene,
        "--out",
        out.to_str().expect("utf-8 path"),
        "--quiet",
        "--frames",
        "2",
        "--backend",
        backend,
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{scene} {backend}: {}",
        describe(&o)
    );
    assert!(
        String::from_utf8_lossy(&o.stderr).contains(&format!("backend: {backend}")),
        "{scene}: {}",
        describe(&o)
    );
    let stats = fs::read_to_string(out.join("stats.jsonl")).expect("stats.jsonl");
    let rows: Vec<serde_json::Value> = stats
        .lines()
        .map(|l| serde_json::from_str(l).expect("one JSON object per line"))
        .collect();
    assert_eq!(rows.len(), 3, "{scene} {backend}: {stats}");
    for (frame, row) in rows.iter().enumerate() {
        let object = row.as_object().expect("a JSON object");
        for (key, value) in object {
            assert!(
                !value.is_null(),
                "{scene} {backend}: {key} is null in {row}"
            );
            if let Some(x) = value.as_f64() {
                assert!(x.is_finite(), "{scene} {backend}: {key} = {x} in {row}");
            }
        }
        assert_eq!(
            row["particles_in_solid"].as_u64(),
            Some(0),
            "{scene} {backend}: {row}"
        );
        let ply = surge_io::read_ply(&out.join(format!("frame_{frame:06}.ply"))).expect("frame");
        assert_eq!(
            Some(ply.positions.len() as u64),
            row["particles"].as_u64(),
            "{scene} {backend}: {row}"
        );
        assert!(
            ply.positions.iter().all(|p| p.is_finite()),
            "{scene} {backend}: frame {frame} has a non-finite position"
        );
    }
    rows
}

/// `scene` at half resolution (`cell_size` 0.02 instead of 0.01; the sizes stay whole numbers of
/// cells), written into `dir`.
fn half_resolution(dir: &TestDir, scene: &str) -> String {
    let text =
        fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(scene)).expect("scene");
    let coarse = text.replace("\ncell_size = 0.01\n", "\ncell_size = 0.02\n");
    assert_ne!(coarse, text, "{scene}: no `cell_size = 0.01` line");
    let path = write_scene(dir.path(), "half.toml", &coarse);
    path.to_str().expect("utf-8 path").to_owned()
}

/// The splash's ball is the voxelised sphere its comment describes: the particles above the pool
/// at frame 0 fill exactly the 552 cells whose centres lie within 5 cm of (0.2, 0.22, 0.2), 8 per
/// cell, and all lie within the cells' reach of that centre; the ball falls and no particle is
/// lost, at full resolution on the CPU and at half resolution on both backends (same counts).
#[test]
fn sphere_splash_example_runs_on_both_backends() {
    let dir = TestDir::new("example-test", "splash");
    let scene = "examples/scenes/sphere_splash.toml";
    let rows = run_two_frames(&dir, scene, "cpu", "full");
    let ball = 552 * 8;
    for row in &rows {
        assert_eq!(
            row["particles"].as_u64(),
            Some(40 * 6 * 40 * 8 + ball),
            "{row}"
        );
    }
    assert!(
        rows[2]["max_speed"].as_f64().expect("max_speed") > 0.3,
        "{}",
        rows[2]
    );
    let ply = surge_io::read_ply(&dir.0.join("full/frame_000000.ply")).expect("frame 0");
    let centre = glam::Vec3::new(0.2, 0.22, 0.2);
    let above: Vec<_> = ply.positions.iter().filter(|p| p.y > 0.06).collect();
    assert_eq!(above.len() as u64, ball);
    // A cell centre within 5 cm, plus at most half a cell diagonal (0.866 cm).
    let reach = 0.05 + 0.5 * 0.01 * 3f32.sqrt() + 1e-5;
    assert!(above.iter().all(|p| (**p - centre).length() <= reach));
    let half = half_resolution(&dir, scene);
    let backends = ["cpu", "gpu"]
        .into_iter()
        .filter(|b| !gpu_skipped() || *b == "cpu");
    let mut counts = Vec::new();
    for backend in backends {
        let rows = run_two_frames(&dir, &half, backend, &format!("half-{backend}"));
        assert!(
            rows[2]["max_speed"].as_f64().expect("max_speed") > 0.3,
            "{backend}"
        );
        counts.push(
            rows.iter()
                .map(|r| r["particles"].as_u64())
                .collect::<Vec<_>>(),
        );
    }
    assert!(counts.windows(2).all(|w| w[0] == w[1]), "{counts:?}");
}

/// The rotating paddle: the emitter adds particles every frame (and nothing else changes the
/// count) and no particle enters the turning paddle or the shaft, at full resolution on the CPU
/// and at half resolution on both backends, with the same particle counts.
#[test]
fn rotating_paddle_example_runs_on_both_backends() {
    let dir = TestDir::new("example-test", "paddle");
    let scene = "examples/scenes/rotating_paddle.toml";
    let check = |rows: &[serde_json::Value], what: &str| {
        for w in rows.windows(2) {
            let emitted = w[1]["particles_emitted"]
                .as_u64()
                .expect("particles_emitted");
            assert!(emitted > 0, "{what}: {}", w[1]);
            assert_eq!(
                w[1]["particles"].as_u64(),
                Some(w[0]["particles"].as_u64().expect("particles") + emitted),
                "{what}: {}",
                w[1]
            );
        }
    };
    check(&run_two_frames(&dir, scene, "cpu", "full"), "cpu");
    let half = half_resolution(&dir, scene);
    let backends = ["cpu", "gpu"]
        .into_iter()
        .filter(|b| !gpu_skipped() || *b == "cpu");
    let mut counts = Vec::new();
    for backend in backends {
        let rows = run_two_frames(&dir, &half, backend, &format!("half-{backend}"));
        check(&rows, backend);
        counts.push(
            rows.iter()
                .map(|r| r["particles"].as_u64())
                .collect::<Vec<_>>(),
        );
    }
    assert!(counts.windows(2).all(|w| w[0] == w[1]), "{counts:?}");
}

/// The tap under surface tension: at half resolution (1 mm cells) on both backends the capillary
/// limit √(ρΔx³/(2πσ)) = 1.5 ms, not the flow, sets the substeps (12 a 1/60 s frame), the tap adds
/// particles every frame, and both backends emit the same counts.
#[test]
fn tap_example_runs_on_both_backends_at_the_capillary_step() {
    let dir = TestDir::new("example-test", "tap");
    let scene = "examples/scenes/tap.toml";
    let text =
        fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(scene)).expect("scene");
    let coarse = text.replace("\ncell_size = 0.0005\n", "\ncell_size = 0.001\n");
    assert_ne!(coarse, text, "{scene}: no `cell_size = 0.0005` line");
    let half = write_scene(dir.path(), "half.toml", &coarse);
    let half = half.to_str().expect("utf-8 path");
    let capillary = (1000.0f64 * 1e-9 / (2.0 * std::f64::consts::PI * 0.072)).sqrt();
    let substeps = ((1.0 / 60.0) / capillary).ceil() as u64;
    assert_eq!(substeps, 12);
    let backends = ["cpu", "gpu"]
        .into_iter()
        .filter(|b| !gpu_skipped() || *b == "cpu");
    let mut counts = Vec::new();
    for backend in backends {
        let rows = run_two_frames(&dir, half, backend, &format!("half-{backend}"));
        for pair in rows.windows(2) {
            assert!(
                pair[1]["particles"].as_u64() > pair[0]["particles"].as_u64(),
                "{backend}: the tap adds particles: {} then {}",
                pair[0],
                pair[1]
            );
        }
        for row in &rows[1..] {
            assert!(
                row["substeps"].as_u64().expect("substeps") >= substeps,
                "{backend}: {row}"
            );
        }
        counts.push(
            rows.iter()
                .map(|r| r["particles"].as_u64())
                .collect::<Vec<_>>(),
        );
    }
    assert!(counts.windows(2).all(|w| w[0] == w[1]), "{counts:?}");
}
