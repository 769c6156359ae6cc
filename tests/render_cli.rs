//! `surge render` of the default scene's frame 0 on the test adapter (lavapipe in CI): a PNG of the
//! requested size, not blank, matching the stored reference image; the obstacles of `--scene`
//! where the camera puts them; `--gif` previews of the whole bake and their usage errors.
//!
//! To regenerate the reference after an intended change of the renderer:
//! `surge run --backend cpu --frames 0 --out /tmp/r && surge render /tmp/r --size 160x90 &&
//! cp /tmp/r/render_000000.png tests/data/render_dam_break_000000.png` (and look at it).

use std::fs;
use std::path::PathBuf;

use glam::Vec3;
use image::AnimationDecoder as _;
use surge_gpu::render::{Camera, OBSTACLE_COLOUR};

mod common;
use common::{TestDir, gpu_skipped, stderr, surge};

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

/// The scene of the obstacle and GIF tests: a 16 x 8 x 8 cm tank with a static box at
/// (0.12, 0.02, 0.04), a cylinder moving between keyframes and a mesh cube.
const OBSTACLE_SCENE: &str = "tests/data/usd_export.toml";

/// A fresh bake of [`OBSTACLE_SCENE`]: frames 0 to 3 with their meshes, CPU backend.
fn bake_obstacle_scene(name: &str) -> TestDir {
    let dir = TestDir::new("render", name);
    let o = surge(&[
        "run",
        OBSTACLE_SCENE,
        "--out",
        dir.path().to_str().expect("utf-8"),
        "--backend",
        "cpu",
        "--frames",
        "3",
        "--mesh",
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    dir
}

/// Whether pixel `p` has the obstacles' hue: [`OBSTACLE_COLOUR`] times one shading factor (the
/// renderer lights obstacles without highlights), up to rounding.
fn obstacle_coloured(p: &image::Rgba<u8>) -> bool {
    let [r, g, b, _] = p.0.map(f32::from);
    let [cr, cg, cb] = OBSTACLE_COLOUR;
    r > 40.0 && (g / r - cg / cr).abs() < 0.05 && (b / r - cb / cr).abs() < 0.05
}

/// Obstacle-coloured pixels of `img` within `radius` pixels of world point `p` as the default
/// camera of the obstacle scene's domain sees it.
fn obstacle_pixels_near(img: &image::RgbaImage, p: Vec3, radius: f32) -> usize {
    let camera = Camera::framing(Vec3::new(0.16, 0.08, 0.08));
    let (w, h) = img.dimensions();
    let (cx, cy) = camera.project(p, w, h).expect("in front of the camera");
    assert!(
        (0.0..w as f32).contains(&cx) && (0.0..h as f32).contains(&cy),
        "{p} projects to ({cx}, {cy}), outside the image"
    );
    img.enumerate_pixels()
        .filter(|(x, y, px)| {
            let (dx, dy) = (*x as f32 + 0.5 - cx, *y as f32 + 0.5 - cy);
            dx * dx + dy * dy <= radius * radius && obstacle_coloured(px)
        })
        .count()
}

/// With `--scene` the box obstacle is drawn in the obstacle colour where its centre projects, at
/// every frame; the moving cylinder is where its keyframes put it at frame k's time k/fps (at its
/// first keyframe's position in frame 0, its last one's in frame 3); without `--scene` no pixel
/// of the image has the obstacle colour.
#[test]
fn scene_obstacles_are_drawn_at_their_pose() {
    if gpu_skipped() {
        return;
    }
    let dir = bake_obstacle_scene("obstacles");
    let frame = |k: u32| {
        image::open(dir.path().join(format!("render_{k:06}.png")))
            .expect("png")
            .to_rgba8()
    };
    let args = |extra: &[&'static str]| {
        let mut a = vec![
            "render",
            dir.path().to_str().expect("utf-8"),
            "--size",
            "160x90",
        ];
        a.extend_from_slice(extra);
        let o = surge(&a);
        assert_eq!(o.status.code(), Some(0), "{extra:?}: {}", stderr(&o));
    };
    let box_centre = Vec3::new(0.12, 0.02, 0.04);
    // The cylinder's top half, at its first and last keyframe positions.
    let (cyl_first, cyl_last) = (Vec3::new(0.13, 0.055, 0.05), Vec3::new(0.11, 0.055, 0.05));

    args(&[]);
    for k in 0..=3 {
        let img = frame(k);
        let n = img.pixels().filter(|p| obstacle_coloured(p)).count();
        assert_eq!(
            n, 0,
            "frame {k} without --scene: {n} obstacle-coloured pixels"
        );
    }

    args(&["--scene", OBSTACLE_SCENE]);
    let (first, last) = (frame(0), frame(3));
    for (k, img) in [(0, &first), (3, &last)] {
        let n = obstacle_pixels_near(img, box_centre, 3.0);
        assert!(
            n >= 20,
            "frame {k}: {n} obstacle-coloured pixels at the box's centre"
        );
    }
    let near = |img, p| obstacle_pixels_near(img, p, 2.0);
    assert!(
        near(&first, cyl_first) >= 10,
        "frame 0: no cylinder at its first keyframe"
    );
    assert!(
        near(&last, cyl_last) >= 10,
        "frame 3: no cylinder at its last keyframe"
    );
    assert_eq!(
        near(&first, cyl_last),
        0,
        "frame 0: the cylinder is at its last keyframe"
    );
    assert_eq!(
        near(&last, cyl_first),
        0,
        "frame 3: the cylinder is at its first keyframe"
    );
}

/// The decoded frames of a GIF: (width, height, delay in ms) each.
fn gif_frames(path: &std::path::Path) -> Vec<(u32, u32, f64)> {
    let file = std::io::BufReader::new(fs::File::open(path).expect("open gif"));
    let decoder = image::codecs::gif::GifDecoder::new(file).expect("a GIF");
    decoder
        .into_frames()
        .map(|f| {
            let f = f.expect("a GIF frame");
            let (num, den) = f.delay().numer_denom_ms();
            let (w, h) = f.buffer().dimensions();
            (w, h, f64::from(num) / f64::from(den))
        })
        .collect()
}

/// `--gif FILE`: every frame of the bake at --size, shown 1/fps s each (30 fps: 30 ms in
/// GIF's centiseconds), beside the PNGs; `--gif-step 2` keeps frames 0 and 2; `--no-png` writes
/// the GIF alone.
#[test]
fn gif_holds_every_step_th_frame_of_the_bake() {
    if gpu_skipped() {
        return;
    }
    let dir = bake_obstacle_scene("gif");
    let d = dir.path().to_str().expect("utf-8");
    let all = dir.path().join("all.gif");
    let o = surge(&[
        "render",
        d,
        "--size",
        "160x90",
        "--scene",
        OBSTACLE_SCENE,
        "--gif",
        all.to_str().expect("utf-8"),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let frames = gif_frames(&all);
    assert_eq!(frames.len(), 4, "{frames:?}");
    for &(w, h, delay) in &frames {
        assert_eq!((w, h), (160, 90));
        assert!((delay - 1000.0 / 30.0).abs() <= 5.0, "delay {delay} ms");
    }
    for k in 0..=3 {
        let png = dir.path().join(format!("render_{k:06}.png"));
        assert!(png.is_file(), "{}", png.display());
        fs::remove_file(png).expect("rm png");
    }

    // Without --scene the frame rate comes from stats.jsonl (30 fps as well).
    let step = dir.path().join("step.gif");
    let o = surge(&[
        "render",
        d,
        "--size",
        "160x90",
        "--gif",
        step.to_str().expect("utf-8"),
        "--gif-step",
        "2",
        "--no-png",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let frames = gif_frames(&step);
    assert_eq!(frames.len(), 2, "{frames:?}");
    assert!(frames.iter().all(|&(w, h, _)| (w, h) == (160, 90)));
    assert!((frames[0].2 - 1000.0 / 30.0).abs() <= 5.0, "{frames:?}");
    let pngs = fs::read_dir(dir.path())
        .expect("ls")
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().ends_with(".png"))
        .count();
    assert_eq!(pngs, 0, "--no-png wrote {pngs} PNGs");
}

/// A `--gif` that cannot be written (a missing directory, not a .gif name, a directory),
/// `--gif-step 0`, and `--gif-step` or `--no-png` without `--gif` exit 2 with a message naming
/// the option, before anything is rendered or written.
#[test]
fn bad_gif_options_exit_2() {
    let dir = TestDir::new("render", "gif-usage");
    let d = dir.path().to_str().expect("utf-8");
    let missing = dir.path().join("no/such/dir/a.gif");
    // A directory whose name ends in .gif.
    let gif_dir = TestDir::new("render", "dir.gif");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--gif", missing.to_str().expect("utf-8")], "--gif"),
        (vec!["--gif", "preview.png"], "--gif"),
        (
            vec!["--gif", gif_dir.path().to_str().expect("utf-8")],
            "--gif",
        ),
        (vec!["--gif", "a.gif", "--gif-step", "0"], "--gif-step"),
        (vec!["--gif", "a.gif", "--gif-step", "x"], "--gif-step"),
        (vec!["--gif-step", "2"], "--gif"),
        (vec!["--no-png"], "--gif"),
    ];
    for (extra, names) in cases {
        let mut args = vec!["render", d];
        args.extend(&extra);
        let o = surge(&args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {err}");
        assert!(err.contains(names), "{extra:?}: {err}");
        assert!(
            !std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("a.gif")
                .exists()
        );
    }
    assert_eq!(fs::read_dir(dir.path()).expect("ls").count(), 0);
}
