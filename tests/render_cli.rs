//! `surge render` of the default scene's frame 0 on the test adapter (lavapipe in CI): a PNG of the
//! requested size, not blank, matching the stored reference image.
//!
//! To regenerate the reference after an intended change of the renderer:
//! `surge run --backend cpu --frames 0 --out /tmp/r && surge render /tmp/r --size 160x90 &&
//! cp /tmp/r/render_000000.png tests/data/render_dam_break_000000.png` (and look at it).

use std::fs;
use std::path::PathBuf;
use std::process::Command;

fn surge(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_surge"))
        .args(args)
        .output()
        .expect("run surge")
}

#[test]
fn render_of_the_dam_break_matches_the_reference() {
    // Only SURGE_SKIP_GPU_TESTS=1 skips it (as every GPU test); a missing adapter fails.
    if std::env::var("SURGE_SKIP_GPU_TESTS").is_ok_and(|v| v == "1") {
        eprintln!("SURGE_SKIP_GPU_TESTS=1: skipping a GPU test");
        return;
    }
    let dir: PathBuf = std::env::temp_dir().join(format!("surge-render-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    let out = dir.to_str().expect("utf-8");
    let o = surge(&[
        "run",
        "--backend",
        "cpu",
        "--frames",
        "0",
        "--quiet",
        "--out",
        out,
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let o = surge(&["render", out, "--size", "160x90"]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let img = image::open(dir.join("render_000000.png"))
        .expect("png")
        .to_rgba8();
    let _ = fs::remove_dir_all(&dir);
    assert_eq!(img.dimensions(), (160, 90));
    let background = surge_gpu::render::BACKGROUND;
    let liquid = img.pixels().filter(|p| p.0 != background).count();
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
