//! Truncated input files through the `surge` binary: a particle PLY cut short makes
//! `surge mesh` and `surge render` exit 2 naming the file, a surface mesh OBJ or PLY cut short
//! makes `surge render` exit 2, and a mesh obstacle's OBJ cut short makes `surge check` and
//! `surge run` exit 2 before anything is simulated — never a panic, never a silently smaller
//! input. (`surge run` reads no particle PLY: initial particles come from the scene, `--resume`
//! from checkpoints, whose truncation `tests/checkpoint.rs` covers.)

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Output;

mod common;
use common::{TestDir, describe, gpu_skipped, surge, write_scene};

const TINY: &str = "[domain]\nsize = [0.1, 0.05, 0.05]\ncell_size = 0.01\n[time]\nfps = 30\nframes = 2\n[[fluid]]\nmin = [0.0, 0.0, 0.0]\nmax = [0.03, 0.03, 0.05]\n";

/// Exit 2 with a message naming `file`, no panic.
fn assert_refused(o: &Output, file: &str, what: &str) {
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{what}: {}", describe(o));
    assert!(e.contains(file), "{what}: names {file}: {e}");
    assert!(!e.contains("panicked"), "{what}: {e}");
}

/// A bake of the tiny scene with meshes in `format`, frames 0..=2.
fn bake(dir: &TestDir, format: &str) -> PathBuf {
    let scene = write_scene(dir.path(), "tiny.toml", TINY);
    let out = dir.0.join(format!("out-{format}"));
    let o = surge(&[
        "run",
        scene.to_str().expect("utf-8"),
        "--backend",
        "cpu",
        "--quiet",
        "--mesh",
        "--mesh-format",
        format,
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert!(o.status.success(), "{}", describe(&o));
    out
}

/// Cut points of a file of `len` bytes: in the header, a third, half, and two bytes short (one
/// short may only drop an OBJ's final line break).
fn cuts(len: usize) -> [usize; 4] {
    [20.min(len - 1), len / 3, len / 2, len - 2]
}

#[test]
fn a_truncated_particle_ply_is_refused_by_mesh_and_render() {
    let dir = TestDir::new("hostile-test", "ply");
    let out = bake(&dir, "obj");
    let frame = out.join("frame_000001.ply");
    let whole = fs::read(&frame).expect("frame");
    for cut in cuts(whole.len()) {
        fs::write(&frame, &whole[..cut]).expect("truncate");
        let o = surge(&["mesh", out.to_str().expect("utf-8")]);
        assert_refused(&o, "frame_000001.ply", &format!("surge mesh, cut {cut}"));
        assert!(
            String::from_utf8_lossy(&o.stderr).contains("truncated"),
            "says why: {}",
            describe(&o)
        );
        if !gpu_skipped() {
            let o = surge(&["render", out.to_str().expect("utf-8"), "--size", "64x48"]);
            assert_refused(&o, "frame_000001.ply", &format!("surge render, cut {cut}"));
        }
    }
}

#[test]
fn a_truncated_surface_mesh_is_refused_by_render() {
    if gpu_skipped() {
        return;
    }
    let dir = TestDir::new("hostile-test", "mesh");
    for format in ["obj", "ply"] {
        let out = bake(&dir, format);
        let name = format!("mesh_000001.{format}");
        let mesh = out.join(&name);
        let whole = fs::read(&mesh).expect("mesh");
        for cut in cuts(whole.len()) {
            fs::write(&mesh, &whole[..cut]).expect("truncate");
            let o = surge(&["render", out.to_str().expect("utf-8"), "--size", "64x48"]);
            assert_refused(&o, &name, &format!("surge render, {name} cut {cut}"));
        }
    }
}

#[test]
fn a_truncated_obstacle_obj_is_refused_before_running() {
    let dir = TestDir::new("hostile-test", "obj");
    let cube =
        fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/cube.obj"))
            .expect("cube.obj");
    let scene = write_scene(
        dir.path(),
        "obstacle.toml",
        "[domain]\nsize = [0.2, 0.1, 0.1]\ncell_size = 0.01\n[time]\nframes = 1\n[[fluid]]\n\
         min = [0.0, 0.0, 0.0]\nmax = [0.05, 0.05, 0.1]\n[[obstacle]]\nshape = \"mesh\"\n\
         file = \"cut.obj\"\nscale = 0.03\ncenter = [0.1, 0.02, 0.02]\n",
    );
    let scene = scene.to_str().expect("utf-8");
    // Every line break (a file that still parses, with faces missing) and a few mid-line cuts.
    let mut points: Vec<usize> = cube
        .char_indices()
        .filter(|&(_, c)| c == '\n')
        .map(|(i, _)| i + 1)
        .filter(|&i| i < cube.len())
        .collect();
    points.extend([cube.len() / 2 + 3, cube.len() - 3]);
    for cut in points {
        fs::write(dir.0.join("cut.obj"), &cube[..cut]).expect("truncate");
        let o = surge(&["check", scene]);
        assert_refused(&o, "cut.obj", &format!("surge check, cut {cut}"));
        let out = dir.0.join("out");
        let o = surge(&[
            "run",
            scene,
            "--backend",
            "cpu",
            "--quiet",
            "--out",
            out.to_str().expect("utf-8"),
        ]);
        assert_refused(&o, "cut.obj", &format!("surge run, cut {cut}"));
        assert!(!out.join("frame_000000.ply").exists(), "nothing simulated");
    }
    // The whole file is fine.
    fs::write(dir.0.join("cut.obj"), &cube).expect("restore");
    let o = surge(&["check", scene]);
    assert!(o.status.success(), "{}", describe(&o));
}
