//! `surge export DIR --usd FILE.usda` against its contract: a bake of tests/data/usd_export.toml
//! (3 frames, meshes, static box and mesh obstacles and a moving cylinder) exports with and without its scene, the
//! particles of every frame come back bit for bit, and bad input exits 2 naming the file, leaving
//! no stage and no temporaries behind. tests/python/test_usd.py checks the same stage with Pixar's
//! own USD library.

use std::fs;
use std::path::{Path, PathBuf};

use surge_io::read_ply;

mod common;
use common::{TestDir, describe, stderr, surge, surge_env, text, write_scene};

const SCENE: &str = "tests/data/usd_export.toml";

/// Bakes the test scene (3 frames after frame 0, with meshes) into `dir/bake`.
fn bake(dir: &TestDir) -> PathBuf {
    let out = dir.path().join("bake");
    let o = surge(&[
        "run",
        SCENE,
        "--backend",
        "cpu",
        "--quiet",
        "--mesh",
        "--out",
        out.to_str().expect("utf-8 path"),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    out
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// The samples of `attribute` (e.g. `point3f[] points`) of the first prim that has it, by time
/// code, as the text between the brackets.
fn samples<'a>(stage: &'a str, attribute: &str) -> Vec<(u32, &'a str)> {
    let block = stage
        .split(&format!("{attribute}.timeSamples = {{\n"))
        .nth(1)
        .and_then(|b| b.split("\n        }").next())
        .unwrap_or_else(|| panic!("no {attribute} samples"));
    block
        .lines()
        .map(|l| {
            let (code, value) = l.trim().split_once(": ").expect("k: value");
            (code.parse().expect("time code"), value)
        })
        .collect()
}

/// `[(x, y, z), …],` → the floats.
fn floats(value: &str) -> Vec<f32> {
    value
        .trim_end_matches(',')
        .split(['[', ']', '(', ')', ','])
        .map(str::trim)
        .filter(|t| !t.is_empty())
        .map(|t| t.parse().expect("float"))
        .collect()
}

/// Names in `dir` other than the bake's own files (a stage or leftover temporaries).
fn extra_files(dir: &Path) -> Vec<String> {
    fs::read_dir(dir)
        .expect("list")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|n| {
            !(n.starts_with("frame_")
                || n.starts_with("mesh_")
                || n == "stats.jsonl"
                || n == "bake")
        })
        .collect()
}

#[test]
fn a_bake_exports_with_and_without_its_scene() {
    let dir = TestDir::new("export-cli", "ok");
    let out = bake(&dir);
    let stage_path = dir.path().join("bake.usda");
    let o = surge(&["export", s(&out), "--usd", s(&stage_path), "--scene", SCENE]);
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    assert!(
        text(&o.stdout).starts_with("exported frames 0 to 3 at 30 fps"),
        "{}",
        describe(&o)
    );
    let stage = fs::read_to_string(&stage_path).expect("stage");
    assert!(stage.starts_with("#usda 1.0\n(\n    defaultPrim = \"Surge\"\n"));
    for line in [
        "    endTimeCode = 3\n",
        "    framesPerSecond = 30\n",
        "    metersPerUnit = 1\n",
        "    startTimeCode = 0\n",
        "    timeCodesPerSecond = 30\n",
        "    upAxis = \"Y\"\n",
        "def Xform \"Surge\"\n",
        "    def Points \"Particles\"\n",
        "    def Mesh \"Surface\"\n",
        "        def Cube \"obstacle_0\"\n",
        "        def Cylinder \"obstacle_1\"\n",
        "        def Mesh \"obstacle_2\"\n",
        "            double3 xformOp:translate.timeSamples = {\n",
    ] {
        assert!(stage.contains(line), "no {line:?} in\n{}", &stage[..2000]);
    }
    // Every frame's particles, bit for bit; widths are the spacing 0.01 / 8^(1/3).
    let points = samples(&stage, "point3f[] points");
    let velocities = samples(&stage, "vector3f[] velocities");
    let widths = samples(&stage, "float[] widths");
    assert_eq!(points.iter().map(|p| p.0).collect::<Vec<_>>(), [0, 1, 2, 3]);
    for f in 0..4u32 {
        let ply = read_ply(&out.join(format!("frame_{f:06}.ply"))).expect("frame");
        let expect: Vec<u32> = ply
            .positions
            .iter()
            .flat_map(|p| p.to_array())
            .map(f32::to_bits)
            .collect();
        let got: Vec<u32> = floats(points[f as usize].1)
            .into_iter()
            .map(f32::to_bits)
            .collect();
        assert_eq!(got, expect, "frame {f} positions");
        let v: Vec<f32> = ply
            .velocities
            .expect("velocities")
            .iter()
            .flat_map(|v| v.to_array())
            .collect();
        assert_eq!(floats(velocities[f as usize].1), v, "frame {f} velocities");
        let w = floats(widths[f as usize].1);
        assert_eq!(w.len(), ply.positions.len());
        assert!(w.iter().all(|&w| w == 0.005), "frame {f} widths");
    }
    assert_eq!(extra_files(&out), Vec::<String>::new());
    assert_eq!(extra_files(dir.path()), ["bake.usda"]);

    // Without the scene: the frame rate from stats.jsonl, no obstacles, the same particles.
    let bare = dir.path().join("bare.usda");
    let o = surge(&["export", s(&out), "--usd", s(&bare)]);
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let bare = fs::read_to_string(&bare).expect("stage");
    assert!(
        bare.contains("    timeCodesPerSecond = 30\n"),
        "{bare:.600}"
    );
    assert!(!bare.contains("Obstacles"));
    assert_eq!(samples(&bare, "point3f[] points"), points);
    // --fps and --width override.
    let o = surge(&[
        "export",
        s(&out),
        "--usd",
        s(&dir.path().join("fast.usda")),
        "--fps",
        "48",
        "--width",
        "0.02",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let fast = fs::read_to_string(dir.path().join("fast.usda")).expect("stage");
    assert!(fast.contains("    timeCodesPerSecond = 48\n"));
    assert!(
        floats(samples(&fast, "float[] widths")[0].1)
            .iter()
            .all(|&w| w == 0.02)
    );
}

#[test]
fn bad_input_exits_2_naming_the_file() {
    let dir = TestDir::new("export-cli", "bad");
    let out = bake(&dir);
    let stage = dir.path().join("x.usda");
    let fails = |args: &[&str], needle: &str| {
        let o = surge(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", describe(&o));
        assert!(
            stderr(&o).contains(needle),
            "{args:?}: want {needle:?}: {}",
            describe(&o)
        );
        assert!(!stderr(&o).contains("panicked"), "{}", describe(&o));
        assert!(!stage.exists(), "{args:?} left a stage");
    };
    // Other extensions than .usda.
    let usdc = dir.path().join("x.usdc");
    fails(&["export", s(&out), "--usd", s(&usdc)], "x.usdc: only USDA");
    assert!(!usdc.exists());
    // A missing and an empty directory.
    let missing = dir.path().join("missing");
    fails(
        &["export", s(&missing), "--usd", s(&stage)],
        "missing: cannot list",
    );
    let empty = dir.path().join("empty");
    fs::create_dir(&empty).expect("mkdir");
    fails(
        &["export", s(&empty), "--usd", s(&stage)],
        "no frame_NNNNNN.ply",
    );
    // A bad scene: the loader's FILE:LINE:COL message.
    let bad = write_scene(dir.path(), "bad.toml", "[domain]\nsize = \"big\"\n");
    fails(
        &["export", s(&out), "--usd", s(&stage), "--scene", s(&bad)],
        "bad.toml:2:",
    );
    // --fps and --scene together are a usage error (clap's, exit 2).
    fails(
        &[
            "export",
            s(&out),
            "--usd",
            s(&stage),
            "--scene",
            SCENE,
            "--fps",
            "30",
        ],
        "--fps",
    );
    // No stats.jsonl and no --fps.
    fs::rename(out.join("stats.jsonl"), dir.path().join("stats.jsonl")).expect("mv");
    fails(
        &["export", s(&out), "--usd", s(&stage)],
        "pass --fps or --scene",
    );
    // A gap in the numbering.
    fs::rename(
        out.join("frame_000002.ply"),
        dir.path().join("frame_000002.ply"),
    )
    .expect("mv");
    fails(
        &["export", s(&out), "--usd", s(&stage), "--fps", "30"],
        "frame_000002.ply is missing",
    );
    // An unreadable frame and an unreadable mesh.
    fs::remove_file(out.join("frame_000003.ply")).expect("rm");
    fs::write(out.join("frame_000001.ply"), b"ply\nformat ascii 1.0\n").expect("write");
    fails(
        &["export", s(&out), "--usd", s(&stage), "--fps", "30"],
        "frame_000001.ply",
    );
    fs::remove_file(out.join("frame_000001.ply")).expect("rm");
    fs::write(out.join("mesh_000000.obj"), b"v 0 0\n").expect("write");
    fails(
        &["export", s(&out), "--usd", s(&stage), "--fps", "30"],
        "mesh_000000.obj",
    );
    assert_eq!(extra_files(&out), Vec::<String>::new());
}

/// Frames from another tool (no domain comment, no velocities, no stats.jsonl, numbered from 5):
/// exported with `--fps`, the default width (said on stderr) and time codes from 5.
#[test]
fn frames_of_other_tools_export_with_defaults() {
    let dir = TestDir::new("export-cli", "other");
    let frames = dir.path().join("frames");
    fs::create_dir(&frames).expect("mkdir");
    for f in 5..7u32 {
        let ascii = format!(
            "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n\
             property float z\nend_header\n0.{f} 0.5 0.25\n1 2 3\n"
        );
        fs::write(frames.join(format!("frame_{f:06}.ply")), ascii).expect("write");
    }
    let stage_path = dir.path().join("other.usda");
    let o = surge(&["export", s(&frames), "--usd", s(&stage_path), "--fps", "24"]);
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    assert!(
        stderr(&o).contains(
            "frame_000005.ply: no domain comment in the header, so the particle width is 0.01 m"
        ),
        "{}",
        describe(&o)
    );
    let stage = fs::read_to_string(&stage_path).expect("stage");
    assert!(
        stage.contains("    startTimeCode = 5\n    timeCodesPerSecond = 24\n"),
        "{stage}"
    );
    assert!(stage.contains("    endTimeCode = 6\n"), "{stage}");
    assert_eq!(
        samples(&stage, "point3f[] points"),
        [
            (5, "[(0.5, 0.5, 0.25), (1.0, 2.0, 3.0)],"),
            (6, "[(0.6, 0.5, 0.25), (1.0, 2.0, 3.0)],")
        ]
    );
    assert_eq!(
        samples(&stage, "vector3f[] velocities"),
        [(5, "[],"), (6, "[],")]
    );
    assert_eq!(samples(&stage, "float[] widths")[0], (5, "[0.01, 0.01],"));
    assert!(!stage.contains("Surface") && !stage.contains("Obstacles"));
}

/// A disk that fills up while the stage is assembled (injected with SURGE_TEST_WRITE_FAIL_AT):
/// exit 1 naming the stage, and neither the stage nor any temporary is left.
#[test]
fn a_full_disk_exits_1_and_leaves_nothing() {
    let dir = TestDir::new("export-cli", "full");
    let out = bake(&dir);
    let stage = out.join("full.usda");
    let o = surge_env(
        &["export", s(&out), "--usd", s(&stage), "--scene", SCENE],
        &[("SURGE_TEST_WRITE_FAIL_AT", "full.usda")],
    );
    assert_eq!(o.status.code(), Some(1), "{}", describe(&o));
    assert!(
        stderr(&o).contains("full.usda: write failed: No space left on device"),
        "{}",
        describe(&o)
    );
    assert_eq!(extra_files(&out), Vec::<String>::new());
}
