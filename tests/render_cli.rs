//! `surge render` of the default scene's frame 0 on the test adapter (lavapipe in CI): a PNG of the
//! requested size, not blank, matching the stored reference image.
//!
//! To regenerate the reference after an intended change of the renderer:
//! `surge run --backend cpu --frames 0 --out /tmp/r && surge render /tmp/r --size 160x90 &&
//! cp /tmp/r/render_000000.png tests/data/render_dam_break_000000.png` (and look at it).

use std::fs;
use std::path::PathBuf;

mod common;
use common::{gpu_skipped, stderr, surge};

#[test]
fn render_of_the_dam_break_matches_the_reference() {
    // Only SURGE_SKIP_GPU_TESTS=1 skips it (as every GPU test); a missing adapter fails.
    if gpu_skipped() {
        return;
    }
    let dir = frame_zero("dam-break", false);
    let img = render_image(&dir, &[]);
    let _ = fs::remove_dir_all(&dir);
    assert_eq!(img.dimensions(), (160, 90));
    let liquid = not_background(&img);
    assert!(
        liquid > 300,
        "only {liquid} pixels differ from the background"
    );

    let reference = image::open(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/render_dam_break_000000.png"
    ))
    .expect("reference")
    .to_rgba8();
    assert_eq!(reference.dimensions(), img.dimensions());
    // Tolerance: rasterisers may differ in edge coverage and rounding, not in what is drawn.
    let diffs: Vec<u8> = img
        .as_raw()
        .iter()
        .zip(reference.as_raw())
        .map(|(a, b)| a.abs_diff(*b))
        .collect();
    let mean = diffs.iter().map(|&d| f64::from(d)).sum::<f64>() / diffs.len() as f64;
    let far = diffs
        .chunks(4)
        .filter(|px| px.iter().any(|&d| d > 16))
        .count();
    assert!(mean < 2.0, "mean abs difference {mean:.3}/255");
    assert!(
        (far as f64) < 0.01 * f64::from(160 * 90),
        "{far} pixels differ by more than 16/255"
    );
}

/// A fresh output directory holding the default scene's frame 0, with its mesh when `mesh`.
fn frame_zero(name: &str, mesh: bool) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("surge-render-{}-{name}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    let out = dir.to_str().expect("utf-8");
    let mut args = vec![
        "run",
        "--backend",
        "cpu",
        "--frames",
        "0",
        "--quiet",
        "--out",
        out,
    ];
    if mesh {
        args.push("--mesh");
    }
    let o = surge(&args);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    dir
}

/// Renders `dir` at 160 × 90 with `extra` arguments; the image.
fn render_image(dir: &std::path::Path, extra: &[&str]) -> image::RgbaImage {
    let mut args = vec!["render", dir.to_str().expect("utf-8"), "--size", "160x90"];
    args.extend(extra);
    let o = surge(&args);
    assert_eq!(o.status.code(), Some(0), "{extra:?}: {}", stderr(&o));
    image::open(dir.join("render_000000.png"))
        .expect("png")
        .to_rgba8()
}

/// Pixels that differ between two images of the same size.
fn differing(a: &image::RgbaImage, b: &image::RgbaImage) -> usize {
    assert_eq!(a.dimensions(), b.dimensions());
    a.pixels().zip(b.pixels()).filter(|(p, q)| p != q).count()
}

fn not_background(img: &image::RgbaImage) -> usize {
    let background = surge_gpu::render::BACKGROUND;
    img.pixels().filter(|p| p.0 != background).count()
}

/// `--camera AZIMUTH,ELEVATION[,DISTANCE]`: each valid value moves the camera (a different image,
/// still showing the liquid; negative angles right after the option too); malformed ones exit 2
/// with clap's message naming `--camera`, before any rendering.
#[test]
fn camera_option_moves_the_view_and_rejects_bad_values() {
    if gpu_skipped() {
        return;
    }
    let dir = frame_zero("camera", false);
    let default = render_image(&dir, &[]);
    let mut seen = vec![default];
    for camera in ["120,40", "30,25,0.6", "30,25,3", "-60,-10"] {
        let img = render_image(&dir, &["--camera", camera]);
        assert!(
            not_background(&img) > 100,
            "--camera {camera}: the liquid is out of view"
        );
        for (i, other) in seen.iter().enumerate() {
            let d = differing(&img, other);
            assert!(
                d > 100,
                "--camera {camera}: only {d} pixels differ from image {i}"
            );
        }
        seen.push(img);
    }
    // The same value twice: the same image (the camera is all the option changes).
    assert_eq!(render_image(&dir, &["--camera", "120,40"]), seen[1]);
    for bad in ["1", "a,b", "1,2,3,4", "30,25,0", "30,25,-2", "30,inf", ""] {
        let o = surge(&["render", dir.to_str().expect("utf-8"), "--camera", bad]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "--camera {bad:?}: {err}");
        assert!(err.contains("--camera"), "--camera {bad:?}: {err}");
    }
    let _ = fs::remove_dir_all(&dir);
}

/// A directory with `mesh_NNNNNN.obj` beside its frame renders the mesh: not blank, and not the
/// particle render of the same frame; removing the mesh brings the particle render back.
#[test]
fn directories_with_meshes_render_the_mesh() {
    if gpu_skipped() {
        return;
    }
    let dir = frame_zero("mesh", true);
    assert!(dir.join("mesh_000000.obj").is_file());
    let mesh = render_image(&dir, &[]);
    assert!(
        not_background(&mesh) > 300,
        "only {} pixels differ from the background",
        not_background(&mesh)
    );
    fs::remove_file(dir.join("mesh_000000.obj")).expect("rm mesh");
    let particles = render_image(&dir, &[]);
    let d = differing(&mesh, &particles);
    assert!(
        d > 300,
        "the mesh render differs from the particles' in only {d} pixels"
    );
    // A PLY mesh is found as well, and draws the same surface.
    let o = surge(&["mesh", dir.to_str().expect("utf-8"), "--format", "ply"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let ply = render_image(&dir, &[]);
    assert!(differing(&ply, &particles) > 300);
    let _ = fs::remove_dir_all(&dir);
}
