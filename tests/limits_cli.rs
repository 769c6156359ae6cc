//! Resource limits of the `surge` binary: `--max-memory` refuses what will not fit (exit 2, naming
//! the estimate and the budget), and a disk that fills up while writing a frame ends the run with
//! exit 1 and a clear message, leaving the earlier frames intact and no torn file.

use std::fs;
use std::path::Path;

mod common;
use common::{TestDir, gpu_skipped, stderr, surge_env, write_scene};

/// 10 × 5 × 5 cells, a few hundred particles: a run of a few frames takes well under a second.
const TINY: &str = "[domain]\nsize = [0.1, 0.05, 0.05]\ncell_size = 0.01\n[time]\nfps = 30\nframes = 6\n[[fluid]]\nmin = [0.0, 0.0, 0.0]\nmax = [0.03, 0.03, 0.05]\n";

fn scene_in(dir: &TestDir) -> String {
    let p = write_scene(dir.path(), "tiny.toml", TINY);
    p.to_string_lossy().into_owned()
}

#[test]
fn max_memory_below_the_estimate_is_refused_with_the_figures() {
    let dir = TestDir::new("limits-test", "maxmem");
    let scene = scene_in(&dir);
    for cmd in ["check", "run"] {
        let out = dir.0.join("out");
        let out = out.to_string_lossy();
        let mut args = vec![cmd, &scene, "--max-memory", "64K"];
        if cmd == "run" {
            args.extend(["--backend", "cpu", "--out", &out]);
        }
        let o = surge_env(&args, &[]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{cmd}: {e}");
        assert!(e.contains("tiny.toml"), "{cmd} names the file: {e}");
        assert!(
            e.contains("memory budget of 64.0 KiB"),
            "{cmd} names the budget: {e}"
        );
        assert!(e.contains("KiB of memory"), "{cmd} names the estimate: {e}");
        assert!(!e.contains("panicked"), "{e}");
        // Refused before anything is written.
        assert!(!Path::new(out.as_ref()).join("frame_000000.ply").exists());
    }
    // The same scene under a generous cap is fine.
    let o = surge_env(&["check", &scene, "--max-memory", "1G"], &[]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    // A malformed size is a usage error.
    let o = surge_env(&["check", &scene, "--max-memory", "4X"], &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("not a size"), "{}", stderr(&o));
}

#[test]
fn disk_full_while_writing_a_frame_exits_1_and_tears_nothing() {
    let dir = TestDir::new("limits-test", "diskfull");
    let scene = scene_in(&dir);
    let out = dir.0.join("out");
    let o = surge_env(
        &[
            "run",
            &scene,
            "--backend",
            "cpu",
            "--quiet",
            "--out",
            &out.to_string_lossy(),
        ],
        &[("SURGE_TEST_WRITE_FAIL_AT", "frame_000004.ply")],
    );
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains("frame_000004.ply"), "names the file: {e}");
    assert!(e.contains("No space left on device"), "says why: {e}");
    assert!(!e.contains("panicked"), "{e}");
    // Frames 0 to 3 are complete, readable files; frame 4 and later do not exist; no temporaries.
    for f in 0..4 {
        let p = out.join(format!("frame_{f:06}.ply"));
        let points = surge_io::read_ply(&p).unwrap_or_else(|e| panic!("frame {f}: {e}"));
        assert!(!points.positions.is_empty(), "frame {f} has particles");
    }
    for f in 4..=6 {
        assert!(!out.join(format!("frame_{f:06}.ply")).exists(), "frame {f}");
    }
    let leftovers: Vec<String> = fs::read_dir(&out)
        .expect("out dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporaries left: {leftovers:?}");
}

/// A scene of `cells` (x, y, z metres at 1 cm cells) with liquid in `fluid`, plus `extra` tables.
fn sized_scene(dir: &TestDir, name: &str, size: &str, fluid: &str, extra: &str) -> String {
    let text = format!(
        "[domain]\nsize = [{size}]\ncell_size = 0.01\n[time]\nfps = 30\nframes = 1\n[[fluid]]\n\
         min = [0.0, 0.0, 0.0]\nmax = [{fluid}]\n{extra}"
    );
    let p = write_scene(dir.path(), &format!("{name}.toml"), &text);
    p.to_string_lossy().into_owned()
}

/// `(peak RSS, host estimate)` in bytes of a run with `SURGE_TEST_PEAK_RSS=1`.
fn peak_and_estimate(args: &[&str]) -> (f64, f64) {
    let o = surge_env(args, &[("SURGE_TEST_PEAK_RSS", "1")]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(0), "{args:?}: {e}");
    let line = e
        .lines()
        .find_map(|l| l.strip_prefix("peak rss: "))
        .unwrap_or_else(|| panic!("no peak rss line: {e}"));
    let w: Vec<&str> = line.split_whitespace().collect();
    let number = |s: &str| s.parse::<f64>().unwrap_or_else(|_| panic!("{line}"));
    eprintln!("{}: {line}", args[1]);
    (number(w[0]), number(w[4]))
}

/// The host estimate (`surge_core::memory::host_estimate` plus frame output and the mesher)
/// against the peak RSS of CPU runs, less the RSS of a run of a nearly empty scene (the binary,
/// its threads and libraries): within a factor [0.8, 1.6] for scenes of 65 536 cells and up to
/// 300 000 particles, with viscosity, an obstacle or `--mesh` (measured: 0.97 to 1.42).
#[test]
fn host_estimate_bounds_the_peak_rss_of_cpu_runs() {
    let dir = TestDir::new("limits-test", "rss");
    let out = dir.0.join("out");
    let out = out.to_string_lossy().into_owned();
    let run = |scene: &str, more: &[&str]| {
        let mut args = vec![
            "run",
            scene,
            "--backend",
            "cpu",
            "--threads",
            "2",
            "--quiet",
            "--out",
            &out,
        ];
        args.extend(more);
        peak_and_estimate(&args)
    };
    let tiny = sized_scene(&dir, "tiny", "0.1, 0.05, 0.05", "0.03, 0.03, 0.05", "");
    let (base, _) = run(&tiny, &[]);
    let (size, water) = ("0.64, 0.32, 0.32", "0.32, 0.32, 0.32");
    let cases = [
        ("plain", sized_scene(&dir, "plain", size, water, ""), false),
        (
            "viscous",
            sized_scene(
                &dir,
                "viscous",
                size,
                water,
                "[physics]\nviscosity = 0.01\n",
            ),
            false,
        ),
        (
            "obstacle",
            sized_scene(
                &dir,
                "obstacle",
                size,
                water,
                "[[obstacle]]\nshape = \"sphere\"\nradius = 0.05\ncenter = [0.45, 0.05, 0.16]\n",
            ),
            false,
        ),
        ("mesh", sized_scene(&dir, "mesh", size, water, ""), true),
    ];
    for (name, scene, mesh) in &cases {
        let more: &[&str] = if *mesh { &["--mesh"] } else { &[] };
        let (peak, estimate) = run(scene, more);
        let ratio = estimate / (peak - base);
        eprintln!("{name}: estimate / (peak − base) = {ratio:.3}");
        assert!(
            (0.8..=1.6).contains(&ratio),
            "{name}: estimate {estimate} B, peak RSS {peak} B, base {base} B"
        );
    }
}

#[test]
fn mesh_buffers_count_toward_the_host_budget() {
    let dir = TestDir::new("limits-test", "meshmem");
    let scene = sized_scene(&dir, "s", "0.64, 0.32, 0.32", "0.32, 0.32, 0.32", "");
    let out = dir.0.join("out");
    let out = out.to_string_lossy().into_owned();
    let base = ["run", &scene, "--backend", "cpu", "--quiet", "--out", &out];
    let (_, without) = peak_and_estimate(&base);
    // A cap just above the run without meshes: that run fits, with --mesh it does not.
    let cap = format!("{}", without as u64 + (1 << 20));
    let o = surge_env(&[&base[..], &["--max-memory", &cap]].concat(), &[]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let o = surge_env(
        &[&base[..], &["--max-memory", &cap, "--mesh"]].concat(),
        &[],
    );
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains("s.toml: the run needs about"),
        "names the scene: {e}"
    );
    assert!(e.contains("surface mesher"), "names the part: {e}");
    assert!(
        e.contains("more than the memory budget of"),
        "names the budget: {e}"
    );
}

#[test]
fn gpu_device_estimate_is_checked_against_max_memory() {
    if gpu_skipped() {
        return;
    }
    let dir = TestDir::new("limits-test", "devmem");
    let scene = scene_in(&dir);
    let out = dir.0.join("out");
    let out = out.to_string_lossy().into_owned();
    // The tiny scene needs about 140 KiB of host memory and about 790 KiB on the device (most of
    // it the frame block of 10 000 substep rows and its staging copy).
    let args = ["run", &scene, "--backend", "gpu", "--quiet", "--out", &out];
    let o = surge_env(&[&args[..], &["--max-memory", "400K"]].concat(), &[]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains("GPU backend: the run needs about") && e.contains("of device memory"),
        "names the figure: {e}"
    );
    assert!(e.contains("frame block"), "names the parts: {e}");
    assert!(e.contains("--max-memory cap"), "names the limit: {e}");
    assert!(e.contains("400.0 KiB"), "names the limit's value: {e}");
    assert!(!Path::new(&out).join("frame_000000.ply").exists());
    let o = surge_env(&[&args[..], &["--max-memory", "64M"]].concat(), &[]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}
