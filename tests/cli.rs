//! The `surge` binary against its contract (docs/ARCHITECTURE.md, "Command line, scene and
//! output"): exit codes, messages, output files.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use surge_core::{Scene, load_scene};

mod common;
use common::{TestDir, describe, frame_name, gpu_skipped, surge, surge_command, text, write_scene};

/// A small valid scene: 16 × 8 × 4 cells, 6 × 6 × 4 of them liquid, 3 frames. Line numbers matter:
/// the bad-input cases below point at them.
const TINY: &str = "\
[domain]
size = [0.16, 0.08, 0.04]
cell_size = 0.01
[time]
fps = 30
frames = 3
cfl = 1.0
[physics]
gravity = [0.0, -9.81, 0.0]
[solver]
transfer = \"flip\"
flip_ratio = 0.97
kernel = \"linear\"
[[fluid]]
min = [0.0, 0.0, 0.0]
max = [0.06, 0.06, 0.04]
";

/// `TINY` with line `line` (1-based) replaced by `with` (which may be empty).
fn tiny_with(line: usize, with: &str) -> String {
    TINY.lines()
        .enumerate()
        .map(|(i, l)| if i + 1 == line { with } else { l })
        .fold(String::new(), |s, l| s + l + "\n")
}

struct Bad {
    name: &'static str,
    scene: String,
    key: &'static str,
    line: usize,
}

fn bad_scenes() -> Vec<Bad> {
    let bad = |name, line, with: &str, key, at| Bad {
        name,
        scene: tiny_with(line, with),
        key,
        line: at,
    };
    vec![
        bad(
            "syntax error",
            12,
            "flip_ratio = 0.97 0.5",
            "solver.flip_ratio",
            12,
        ),
        bad("unknown key", 12, "flip_rato = 0.97", "flip_rato", 12),
        bad("wrong type", 5, "fps = \"thirty\"", "time.fps", 5),
        bad(
            "negative size",
            2,
            "size = [-0.16, 0.08, 0.04]",
            "domain.size",
            2,
        ),
        bad(
            "zero cell size",
            3,
            "cell_size = 0.0",
            "domain.cell_size",
            3,
        ),
        bad(
            "non-whole cell count",
            3,
            "cell_size = 0.03",
            "domain.size",
            2,
        ),
        bad(
            "fluid outside the domain",
            16,
            "max = [0.5, 0.06, 0.04]",
            "fluid[0].max",
            16,
        ),
        Bad {
            name: "no fluid",
            scene: TINY
                .lines()
                .take(13)
                .fold(String::new(), |s, l| s + l + "\n"),
            key: "fluid",
            line: 0, // any line: there is no key to point at
        },
        bad("NaN", 7, "cfl = nan", "time.cfl", 7),
        bad(
            "flip_ratio 2",
            12,
            "flip_ratio = 2.0",
            "solver.flip_ratio",
            12,
        ),
        bad(
            "unknown transfer",
            11,
            "transfer = \"flop\"",
            "solver.transfer",
            11,
        ),
        Bad {
            name: "emitter outside the domain",
            scene: format!(
                "{TINY}[[emitter]]\nmin = [0.02, 0.06, 0.01]\nmax = [0.04, 0.09, 0.03]\nvelocity = [0.0, -1.0, 0.0]\n"
            ),
            key: "emitter[0].max",
            line: 19,
        },
        Bad {
            name: "sink sphere reaching outside the domain",
            scene: format!(
                "{TINY}[[sink]]\nshape = \"sphere\"\ncenter = [0.15, 0.02, 0.02]\nradius = 0.03\n"
            ),
            key: "sink[0].radius",
            line: 20,
        },
        bad(
            "unknown kernel",
            13,
            "kernel = \"cubic\"",
            "solver.kernel",
            13,
        ),
    ]
}

/// Whether `stderr` holds `path:LINE` (any line when `line` is 0).
fn names_file_and_line(stderr: &str, path: &Path, line: usize) -> bool {
    let file = path.display().to_string();
    if line > 0 {
        return stderr.contains(&format!("{file}:{line}:"));
    }
    stderr.match_indices(&format!("{file}:")).any(|(i, m)| {
        stderr[i + m.len()..]
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_digit())
    })
}

#[test]
fn bad_scenes_exit_2_naming_file_key_and_line() {
    let dir = TestDir::new("cli-test", "bad");
    let mut failures = Vec::new();
    for (n, case) in bad_scenes().iter().enumerate() {
        let path = write_scene(&dir, &format!("bad{n}.toml"), &case.scene);
        let out = dir.path().join(format!("out{n}"));
        let scene = path.to_str().expect("utf-8 path");
        let out_arg = out.to_str().expect("utf-8 path");
        for args in [
            vec!["check", scene],
            vec!["run", scene, "--out", out_arg, "--quiet"],
        ] {
            let o = surge(&args);
            let stderr = text(&o.stderr);
            let ok = o.status.code() == Some(2)
                && stderr.contains(case.key)
                && names_file_and_line(&stderr, &path, case.line)
                && !stderr.contains("panicked")
                && !out.exists();
            if !ok {
                failures.push(format!(
                    "{} (surge {}): expected exit 2 naming `{}` and {}:{}\n{}",
                    case.name,
                    args[0],
                    case.key,
                    path.display(),
                    case.line,
                    describe(&o)
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

#[test]
fn missing_scene_file_exits_2_naming_it() {
    let o = surge(&["check", "no/such/scene.toml"]);
    assert_eq!(o.status.code(), Some(2), "{}", describe(&o));
    assert!(
        text(&o.stderr).contains("no/such/scene.toml"),
        "{}",
        describe(&o)
    );
}

#[test]
fn bad_usage_exits_2() {
    for args in [
        &["run", "--frames", "many"][..],
        &["run", "--backend", "tpu"],
        &["run", "--threads", "0"],
        &["frobnicate"],
        &["check"],
    ] {
        let o = surge(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", describe(&o));
        assert!(!text(&o.stderr).contains("panicked"), "{}", describe(&o));
    }
}

#[test]
fn shipped_dam_break_checks_ok_and_equals_the_built_in_scene() {
    let o = surge(&["check", "examples/scenes/dam_break.toml"]);
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let stdout = text(&o.stdout);
    assert!(
        stdout.starts_with("examples/scenes/dam_break.toml: ok (80x40x20 cells, ")
            && stdout.contains(" 60 frames)"),
        "{stdout}"
    );

    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/scenes/dam_break.toml");
    let scene = load_scene(&path, None).expect("the shipped scene loads");
    assert_eq!(scene, Scene::dam_break());
}

#[test]
fn unwritable_output_directory_exits_1_naming_it() {
    let dir = TestDir::new("cli-test", "unwritable");
    let scene = write_scene(&dir, "tiny.toml", TINY);
    let file = dir.path().join("plain-file");
    fs::write(&file, b"not a directory").expect("write");
    let mut outs = vec![file.clone(), file.join("sub")];

    // A read-only directory stops everyone but root, who may write anywhere: use it only when a
    // write into it really fails for this user.
    let ro = dir.path().join("read-only");
    fs::create_dir(&ro).expect("mkdir");
    let chmod = Command::new("chmod").arg("0555").arg(&ro).status();
    if chmod.is_ok_and(|s| s.success()) && fs::write(ro.join("probe"), b"x").is_err() {
        outs.push(ro.join("out"));
        outs.push(ro.clone());
    }

    for out in outs {
        let o = surge(&[
            "run",
            scene.to_str().expect("utf-8"),
            "--out",
            out.to_str().expect("utf-8"),
            "--quiet",
        ]);
        let stderr = text(&o.stderr);
        assert_eq!(
            o.status.code(),
            Some(1),
            "{}: {}",
            out.display(),
            describe(&o)
        );
        assert!(
            stderr.contains(&format!(
                "error: cannot write to output directory {}",
                out.display()
            )),
            "{}",
            describe(&o)
        );
        assert!(!stderr.contains("panicked"), "{}", describe(&o));
    }
}

/// The tiny scene with the GPU solver's iteration cap lowered: the GPU records `max_iterations`
/// iterations per substep (idle once converged), which lavapipe pays for.
fn tiny_gpu() -> String {
    TINY.replace(
        "kernel = \"linear\"",
        "kernel = \"linear\"\nmax_iterations = 200",
    )
}

/// `--backend gpu` runs for real on the adapter wgpu finds (lavapipe in CI) and writes the same
/// layout as the CPU backend: every frame, same particle count, a stats row per frame; two GPU runs
/// give byte-identical frames. Without an adapter it must exit 1 naming what to install.
#[test]
fn gpu_backend_writes_frames_and_is_deterministic() {
    if gpu_skipped() {
        return;
    }
    let dir = TestDir::new("cli-test", "gpu");
    let scene = write_scene(&dir, "tiny_gpu.toml", &tiny_gpu());
    let run = |name: &str| {
        let out = dir.path().join(name);
        let o = surge(&[
            "run",
            scene.to_str().expect("utf-8"),
            "--backend",
            "gpu",
            "--out",
            out.to_str().expect("utf-8"),
            "--quiet",
        ]);
        assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
        assert!(
            text(&o.stderr).contains("backend: gpu on "),
            "{}",
            describe(&o)
        );
        out
    };
    let (a, b) = (run("a"), run("b"));
    let cpu = run_tiny(&dir, "cpu", &["--backend", "cpu"]);
    let stats = fs::read_to_string(a.join("stats.jsonl")).expect("stats.jsonl");
    assert_eq!(stats.lines().count(), 4, "{stats}");
    for frame in 0..=3 {
        let name = frame_name(frame);
        let gpu = surge_io::read_ply(&a.join(&name)).expect("GPU frame reads back");
        let reference = surge_io::read_ply(&cpu.join(&name)).expect("CPU frame");
        assert_eq!(
            gpu.positions.len(),
            reference.positions.len(),
            "{name}: particle count"
        );
        assert!(
            gpu.positions.iter().all(|p| p.is_finite()),
            "{name}: non-finite position"
        );
        assert!(
            fs::read(a.join(&name)).expect("frame") == fs::read(b.join(&name)).expect("frame"),
            "{name} differs between two GPU runs"
        );
    }
}

/// `auto` says which backend it chose: a hardware adapter, else the CPU backend with the reason.
#[test]
fn auto_backend_says_what_it_chose() {
    let dir = TestDir::new("cli-test", "auto");
    let scene = write_scene(&dir, "tiny_gpu.toml", &tiny_gpu());
    let out = dir.path().join("out");
    let o = surge(&[
        "run",
        scene.to_str().expect("utf-8"),
        "--out",
        out.to_str().expect("utf-8"),
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let stderr = text(&o.stderr);
    assert!(
        stderr.contains("backend: gpu on ") || stderr.contains("backend: cpu (auto: "),
        "{}",
        describe(&o)
    );
}

#[test]
fn info_lists_adapters_or_says_there_are_none() {
    let o = surge(&["info"]);
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let stdout = text(&o.stdout);
    assert!(
        stdout.trim() == "no GPU adapter found"
            || (stdout.starts_with("adapter 0")
                && stdout.contains("  backend: ")
                && stdout.contains("  max_storage_buffer_binding_size: ")),
        "{}",
        describe(&o)
    );
}

/// Runs the tiny scene into a new directory under `dir` and returns that directory.
fn run_tiny(dir: &TestDir, name: &str, extra: &[&str]) -> PathBuf {
    let scene = write_scene(dir, "tiny.toml", TINY);
    let out = dir.path().join(name);
    let mut args = vec![
        "run",
        scene.to_str().expect("utf-8"),
        "--out",
        out.to_str().expect("utf-8"),
        "--quiet",
    ];
    args.extend_from_slice(extra);
    let o = surge(&args);
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    assert!(text(&o.stdout).contains("done: "), "{}", describe(&o));
    out
}

#[test]
fn tiny_run_writes_every_frame_and_stats_row() {
    let dir = TestDir::new("cli-test", "tiny");
    let out = run_tiny(&dir, "out", &[]);
    let mut count = None;
    for frame in 0..=3 {
        let path = out.join(frame_name(frame));
        let ply = surge_io::read_ply(&path).expect("frame reads back");
        let n = ply.positions.len();
        assert!(n > 0, "{}: no particles", path.display());
        assert_eq!(ply.velocities.as_ref().map(Vec::len), Some(n));
        assert_eq!(*count.get_or_insert(n), n, "particle count changed");
        for p in &ply.positions {
            assert!(
                p.is_finite() && p.cmpge(glam::Vec3::ZERO).all(),
                "{}: {p}",
                path.display()
            );
        }
    }
    assert!(!out.join(frame_name(4)).exists());

    let stats = fs::read_to_string(out.join("stats.jsonl")).expect("stats.jsonl");
    let rows: Vec<serde_json::Value> = stats
        .lines()
        .map(|l| serde_json::from_str(l).expect("one JSON object per line"))
        .collect();
    assert_eq!(rows.len(), 4, "{stats}");
    for (frame, row) in rows.iter().enumerate() {
        assert_eq!(row["frame"], frame as u64, "{row}");
        assert_eq!(row["particles"], count.unwrap_or(0) as u64, "{row}");
        for key in [
            "time",
            "substeps",
            "max_speed",
            "max_divergence",
            "pressure_iterations",
            "pressure_residual",
            "pressure_unconverged",
            "viscosity_iterations",
            "viscosity_residual",
            "viscosity_unconverged",
            "wall_ms",
        ] {
            assert!(row[key].is_number(), "{key} in {row}");
        }
        // The tiny scene is inviscid: the viscosity pass does nothing.
        assert_eq!(row["viscosity_iterations"], 0, "{row}");
        assert_eq!(row["viscosity_unconverged"], 0, "{row}");
        // The default solver settings converge.
        assert_eq!(row["pressure_unconverged"], 0, "{row}");
        assert!(row["pass_ms"].is_object(), "{row}");
    }

    let leftovers: Vec<_> = fs::read_dir(&out)
        .expect("list")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

/// A solve that never converges is not silent: with an iteration cap of 2 every
/// substep's pressure and viscosity solve stops unconverged, `stats.jsonl` counts them and
/// `surge run` warns once per solve and frame, naming the frame, the residual, the tolerance and
/// the key to raise; the same scene with the default cap converges and warns nothing. On both
/// backends (the GPU one unless `SURGE_SKIP_GPU_TESTS=1`).
#[test]
fn unconverged_frames_are_counted_and_warned_about() {
    let dir = TestDir::new("cli-test", "unconverged");
    let viscous = TINY.replace(
        "gravity = [0.0, -9.81, 0.0]",
        "gravity = [0.0, -9.81, 0.0]\nviscosity = 0.01",
    );
    let capped = write_scene(
        &dir,
        "capped.toml",
        &viscous.replace(
            "kernel = \"linear\"",
            "kernel = \"linear\"\nmax_iterations = 2\ntolerance = 1e-6",
        ),
    );
    let normal = write_scene(
        &dir,
        "normal.toml",
        &viscous.replace(
            "kernel = \"linear\"",
            "kernel = \"linear\"\nmax_iterations = 200",
        ),
    );
    let run = |scene: &Path, backend: &str, name: &str| {
        let out = dir.path().join(name);
        let o = surge(&[
            "run",
            scene.to_str().expect("utf-8"),
            "--backend",
            backend,
            "--out",
            out.to_str().expect("utf-8"),
            "--quiet",
        ]);
        assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
        let stats = fs::read_to_string(out.join("stats.jsonl")).expect("stats.jsonl");
        let rows: Vec<serde_json::Value> = stats
            .lines()
            .map(|l| serde_json::from_str(l).expect("one JSON object per line"))
            .collect();
        assert_eq!(rows.len(), 4, "{stats}");
        (text(&o.stderr), rows)
    };
    let gpu = !gpu_skipped();
    for backend in ["cpu", "gpu"].into_iter().filter(|b| gpu || *b == "cpu") {
        let (stderr, rows) = run(&capped, backend, &format!("{backend}-capped"));
        for row in &rows {
            let frame = row["frame"].as_u64().expect("frame");
            let substeps = row["substeps"].as_u64().expect("substeps");
            assert_eq!(row["pressure_unconverged"], substeps, "{backend}: {row}");
            assert_eq!(row["viscosity_unconverged"], substeps, "{backend}: {row}");
            if frame == 0 {
                continue;
            }
            for solve in ["pressure", "viscosity"] {
                let residual = row[format!("{solve}_residual")].as_f64().expect("residual");
                let line = format!(
                    "warning: frame {frame}: the {solve} solve did not converge in any of the \
                     frame's {substeps} substeps (residual {residual:.3e} reached, tolerance \
                     1.000e-6); raise solver.max_iterations (now 2)"
                );
                assert_eq!(
                    stderr.lines().filter(|l| *l == line).count(),
                    1,
                    "{backend}: no line `{line}` in\n{stderr}"
                );
            }
        }
        assert_eq!(
            stderr
                .lines()
                .filter(|l| l.starts_with("warning: "))
                .count(),
            6,
            "{backend}: {stderr}"
        );

        let (stderr, rows) = run(&normal, backend, &format!("{backend}-normal"));
        assert!(!stderr.contains("warning"), "{backend}: {stderr}");
        for row in &rows {
            assert_eq!(row["pressure_unconverged"], 0, "{backend}: {row}");
            assert_eq!(row["viscosity_unconverged"], 0, "{backend}: {row}");
        }
    }
}

#[test]
fn frames_flag_overrides_the_scene() {
    let dir = TestDir::new("cli-test", "frames");
    let out = run_tiny(&dir, "out", &["--frames", "1"]);
    assert!(out.join(frame_name(1)).exists());
    assert!(!out.join(frame_name(2)).exists());
    let stats = fs::read_to_string(out.join("stats.jsonl")).expect("stats.jsonl");
    assert_eq!(stats.lines().count(), 2);
}

#[test]
fn frames_are_byte_identical_across_runs_and_thread_counts() {
    let dir = TestDir::new("cli-test", "determinism");
    let runs = [
        run_tiny(&dir, "a", &[]),
        run_tiny(&dir, "b", &[]),
        run_tiny(&dir, "t1", &["--threads", "1"]),
        run_tiny(&dir, "t2", &["--threads", "2"]),
    ];
    for frame in 0..=3 {
        let name = frame_name(frame);
        let first = fs::read(runs[0].join(&name)).expect("frame");
        for other in &runs[1..] {
            let bytes = fs::read(other.join(&name)).expect("frame");
            assert!(
                bytes == first,
                "{name} differs between {} and {}",
                runs[0].display(),
                other.display()
            );
        }
    }
}

/// `--backend gpu` with no adapter matching `WGPU_ADAPTER_NAME` exits 1 naming it, writing nothing.
#[test]
fn gpu_backend_without_a_matching_adapter_exits_1() {
    let dir = TestDir::new("cli-test", "no-adapter");
    let scene = write_scene(&dir, "tiny.toml", TINY);
    let out = dir.path().join("out");
    let o = surge_command()
        .args([
            "run",
            scene.to_str().expect("utf-8"),
            "--backend",
            "gpu",
            "--out",
        ])
        .arg(&out)
        .env("WGPU_ADAPTER_NAME", "no-such-adapter-anywhere")
        .output()
        .expect("surge runs");
    assert_eq!(o.status.code(), Some(1), "{}", describe(&o));
    let stderr = text(&o.stderr);
    assert!(
        stderr.contains("no-such-adapter-anywhere"),
        "{}",
        describe(&o)
    );
    assert!(!stderr.contains("panicked"), "{}", describe(&o));
    assert!(
        !out.join(frame_name(0)).exists(),
        "nothing is written before the refusal"
    );
}

/// A run that goes unstable stops with exit 1 naming the frame, and the frames written before it
/// stay complete (here frame 0), on both backends.
#[test]
fn unstable_run_exits_1_and_keeps_written_frames() {
    let dir = TestDir::new("cli-test", "unstable");
    let scene = write_scene(
        &dir,
        "wild.toml",
        &TINY.replace("gravity = [0.0, -9.81, 0.0]", "gravity = [0.0, -1e30, 0.0]"),
    );
    let gpu = !gpu_skipped();
    for backend in ["cpu", "gpu"].into_iter().filter(|b| gpu || *b == "cpu") {
        let out = dir.path().join(backend);
        let o = surge(&[
            "run",
            scene.to_str().expect("utf-8"),
            "--backend",
            backend,
            "--out",
            out.to_str().expect("utf-8"),
            "--quiet",
        ]);
        assert_eq!(o.status.code(), Some(1), "{backend}: {}", describe(&o));
        let stderr = text(&o.stderr);
        assert!(
            stderr.contains("unstable at frame 1"),
            "{backend}: {}",
            describe(&o)
        );
        assert!(
            stderr.contains("frames 0 to 0 were written"),
            "{backend}: {}",
            describe(&o)
        );
        assert!(!stderr.contains("panicked"), "{backend}: {}", describe(&o));
        let first = surge_io::read_ply(&out.join(frame_name(0))).expect("frame 0 is complete");
        assert!(!first.positions.is_empty());
        assert!(!out.join(frame_name(1)).exists());
    }
}

/// Runs `surge bench ARGS --json` and parses its stdout.
fn bench_json(args: &[&str]) -> (Output, serde_json::Value) {
    let mut all = vec!["bench"];
    all.extend_from_slice(args);
    all.push("--json");
    let o = surge(&all);
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let doc = serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("stdout is one JSON document ({e}): {}", describe(&o)));
    (o, doc)
}

fn number(v: &serde_json::Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is a number in {v}"))
}

/// The figures every bench entry carries, checked on one entry of the default case.
fn check_default_entry(e: &serde_json::Value, passes: &[&str], substeps: f64) {
    assert_eq!(e["case"], "default", "{e}");
    assert_eq!(e["particles"], 120_000, "{e}");
    assert_eq!(e["cells"], 80 * 40 * 20, "{e}");
    assert_eq!(e["grid"], serde_json::json!([80, 40, 20]), "{e}");
    assert_eq!(number(e, "substeps"), substeps, "{e}");
    let sps = number(e, "substeps_per_s");
    assert!(sps > 0.0, "{e}");
    // ms per substep and substeps per second are the same measurement.
    assert!(
        (number(e, "ms_per_substep") * sps / 1e3 - 1.0).abs() < 1e-9,
        "{e}"
    );
    assert!(number(e, "dt_s") > 0.0, "{e}");
    // A falling column needs a pressure solve every substep.
    assert!(number(e, "pressure_iterations_per_substep") >= 1.0, "{e}");
    let fluid = number(e, "fluid_cells");
    assert!(fluid > 0.0 && fluid <= 64_000.0, "{e}");
    assert!(number(e, "traffic_bytes_per_substep") > 0.0, "{e}");
    assert!(number(e, "achieved_gb_per_s") > 0.0, "{e}");
    assert!(number(e, "bandwidth_gb_per_s") > 0.0, "{e}");
    let profile = &e["profile"];
    assert!(number(profile, "substeps") >= 1.0, "{e}");
    let names: Vec<&str> = profile["passes"]
        .as_array()
        .unwrap_or_else(|| panic!("profile.passes is an array in {e}"))
        .iter()
        .filter_map(|p| p["name"].as_str())
        .collect();
    for pass in passes {
        assert!(names.contains(pass), "pass {pass} missing from {e}");
    }
}

/// `surge bench` on the CPU alone: one valid JSON document with the default case's figures, every
/// CPU pass timed, and the CPU's copy bandwidth.
#[test]
fn bench_cpu_default_case_reports_every_figure_as_json() {
    let (_, doc) = bench_json(&["--backend", "cpu", "--cases", "default", "--substeps", "2"]);
    let results = doc["results"].as_array().expect("results array");
    assert_eq!(results.len(), 1, "{doc}");
    assert_eq!(results[0]["backend"], "cpu");
    check_default_entry(&results[0], &surge_cpu::PASSES, 2.0);
    assert_eq!(results[0]["pass_timing"], "wall_clock", "{doc}");
    assert_eq!(doc["skipped"], serde_json::json!([]), "{doc}");
    let bandwidth = doc["bandwidth"].as_array().expect("bandwidth array");
    assert_eq!(bandwidth.len(), 1, "{doc}");
    assert_eq!(bandwidth[0]["backend"], "cpu");
    assert!(number(&bandwidth[0], "gb_per_s") > 0.0, "{doc}");
    assert!(
        doc["machine"]["cpu"]["threads"].as_u64() >= Some(1),
        "{doc}"
    );
    assert!(doc["machine"]["gpu"].is_null(), "{doc}");
}

/// Bad bench arguments exit 2 naming the bad value.
#[test]
fn bench_bad_arguments_exit_2() {
    for (args, named) in [
        (&["bench", "--cases", "nope"][..], "nope"),
        (&["bench", "--cases", "default,huge"], "huge"),
        (&["bench", "--substeps", "0"], "0"),
        (&["bench", "--backend", "tpu"], "tpu"),
    ] {
        let o = surge(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", describe(&o));
        let stderr = text(&o.stderr);
        assert!(stderr.contains(named), "{args:?}: {}", describe(&o));
        assert!(!stderr.contains("panicked"), "{}", describe(&o));
    }
}

/// `surge bench --backend gpu` without a matching adapter exits 1 with `surge run`'s message.
#[test]
fn bench_gpu_without_a_matching_adapter_exits_1_like_run() {
    let dir = TestDir::new("cli-test", "bench-no-adapter");
    let out = dir.path().join("out");
    let no_adapter = |args: &[&str]| {
        let o = surge_command()
            .args(args)
            .args(["--backend", "gpu"])
            .env("WGPU_ADAPTER_NAME", "no-such-adapter-anywhere")
            .output()
            .expect("surge runs");
        assert_eq!(o.status.code(), Some(1), "{args:?}: {}", describe(&o));
        let stderr = text(&o.stderr);
        let last = stderr.lines().last().unwrap_or("").to_owned();
        assert!(last.starts_with("error: "), "{args:?}: {}", describe(&o));
        last
    };
    let bench = no_adapter(&["bench", "--cases", "default"]);
    assert!(bench.contains("no-such-adapter-anywhere"), "{bench}");
    let run = no_adapter(&["run", "--out", out.to_str().expect("utf-8")]);
    assert_eq!(bench, run);
}

/// `surge bench --backend gpu` on the adapter wgpu finds (lavapipe in CI) times the default case on
/// the GPU and on the CPU in one run, both at the same fixed dt, each against its own copy bandwidth.
#[test]
fn bench_gpu_default_case_reports_both_backends() {
    if gpu_skipped() {
        return;
    }
    let (_, doc) = bench_json(&["--backend", "gpu", "--cases", "default", "--substeps", "1"]);
    let results = doc["results"].as_array().expect("results array");
    let backends: Vec<&str> = results
        .iter()
        .filter_map(|e| e["backend"].as_str())
        .collect();
    assert_eq!(backends, ["gpu", "cpu"], "{doc}");
    check_default_entry(&results[0], &surge_gpu::GPU_PASSES, 1.0);
    check_default_entry(&results[1], &surge_cpu::PASSES, 1.0);
    assert_eq!(results[0]["dt_s"], results[1]["dt_s"], "one dt for both");
    // The GPU's per-pass times come from timestamp queries exactly when the adapter has them.
    let adapter = surge_gpu::GpuContext::headless().expect("the bench's adapter");
    let timestamps = adapter
        .adapter
        .features()
        .contains(wgpu::Features::TIMESTAMP_QUERY);
    let expected = if timestamps {
        "timestamp"
    } else {
        "submission"
    };
    assert_eq!(results[0]["pass_timing"], expected, "{doc}");
    assert_eq!(results[1]["pass_timing"], "wall_clock", "{doc}");
    let bandwidth = doc["bandwidth"].as_array().expect("bandwidth array");
    let kinds: Vec<&str> = bandwidth
        .iter()
        .filter_map(|b| b["backend"].as_str())
        .collect();
    assert_eq!(kinds, ["gpu", "cpu"], "{doc}");
    for b in bandwidth {
        assert!(number(b, "gb_per_s") > 0.0, "{doc}");
    }
    assert!(
        doc["machine"]["gpu"]["name"]
            .as_str()
            .is_some_and(|n| !n.is_empty()),
        "{doc}"
    );
}

/// A small scene with one obstacle table whose last lines the cases below replace. Line numbers
/// matter: line 8 is the obstacle's `shape`, lines 9.. its other keys.
const OBSTACLE_HEAD: &str = "\
[domain]
size = [0.16, 0.08, 0.04]
cell_size = 0.01
[[fluid]]
min = [0.0, 0.0, 0.0]
max = [0.06, 0.06, 0.04]
[[obstacle]]
";

/// Obstacle input errors: a missing OBJ, a file that is not an OBJ (the message names
/// its line too) and keyframes out of time order each exit 2 naming the scene file, line and key,
/// for `check` and `run`, without a panic or output.
#[test]
fn bad_obstacles_exit_2_naming_file_key_and_line() {
    let dir = TestDir::new("cli-test", "bad-obstacles");
    fs::write(
        dir.path().join("broken.obj"),
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n",
    )
    .expect("write obj");
    let cases = [
        (
            "missing OBJ",
            "shape = \"mesh\"\nfile = \"no_such_mesh.obj\"\n",
            "obstacle[0].file",
            9,
            "no_such_mesh.obj",
        ),
        (
            "invalid OBJ",
            "shape = \"mesh\"\nscale = 0.05\nfile = \"broken.obj\"\n",
            "obstacle[0].file",
            10,
            "broken.obj:4:",
        ),
        (
            "keyframes out of order",
            "shape = \"sphere\"\nradius = 0.01\n[[obstacle.keyframe]]\ntime = 0.5\n[[obstacle.keyframe]]\ntime = 0.2\n",
            "obstacle[0].keyframe[1].time",
            13,
            "increasing",
        ),
    ];
    let mut failures = Vec::new();
    for (n, (name, tail, key, line, detail)) in cases.iter().enumerate() {
        let path = write_scene(
            &dir,
            &format!("obst{n}.toml"),
            &format!("{OBSTACLE_HEAD}{tail}"),
        );
        let out = dir.path().join(format!("out{n}"));
        let scene = path.to_str().expect("utf-8 path");
        let out_arg = out.to_str().expect("utf-8 path");
        for args in [
            vec!["check", scene],
            vec![
                "run",
                scene,
                "--out",
                out_arg,
                "--quiet",
                "--backend",
                "cpu",
            ],
        ] {
            let o = surge(&args);
            let stderr = text(&o.stderr);
            let ok = o.status.code() == Some(2)
                && stderr.contains(key)
                && stderr.contains(detail)
                && names_file_and_line(&stderr, &path, *line)
                && !stderr.contains("panicked")
                && !out.exists();
            if !ok {
                failures.push(format!(
                    "{name} (surge {}): expected exit 2 naming `{key}`, `{detail}` and {}:{line}\n{}",
                    args[0],
                    path.display(),
                    describe(&o)
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

/// A scene with a mesh obstacle runs on both backends: `auto`, `--backend cpu` and `--backend gpu`
/// each exit 0 and write `particles_in_solid` = 0 in every stats row.
#[test]
fn mesh_obstacles_run_on_both_backends() {
    let dir = TestDir::new("cli-test", "obstacle-run");
    fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/cube.obj"),
        dir.path().join("cube.obj"),
    )
    .expect("copy obj");
    let tail = "shape = \"mesh\"\nfile = \"cube.obj\"\nscale = 0.03\ncenter = [0.1, 0.02, 0.02]\n\
                [time]\nframes = 2\n";
    let path = write_scene(&dir, "mesh.toml", &format!("{OBSTACLE_HEAD}{tail}"));
    let scene = path.to_str().expect("utf-8 path");
    for backend in ["cpu", "gpu"] {
        let out = dir.path().join(backend);
        let out_arg = out.to_str().expect("utf-8 path");
        let o = surge(&[
            "run",
            scene,
            "--out",
            out_arg,
            "--backend",
            backend,
            "--quiet",
        ]);
        assert_eq!(o.status.code(), Some(0), "{backend}: {}", describe(&o));
        let stats = fs::read_to_string(out.join("stats.jsonl")).expect("stats");
        assert_eq!(stats.lines().count(), 3, "{backend}: {stats}");
        for row in stats.lines() {
            assert!(
                row.contains("\"particles_in_solid\":0,"),
                "{backend}: {row}"
            );
        }
    }
}

/// Analytic obstacles (a box and a moving sphere) run on the GPU backend: exit 0, every frame
/// written, no particle in a solid in any row, with PCG and with Jacobi.
#[test]
fn analytic_obstacles_run_on_the_gpu() {
    let dir = TestDir::new("cli-test", "obstacle-gpu");
    let tail = "shape = \"box\"\nsize = [0.03, 0.03, 0.03]\ncenter = [0.1, 0.015, 0.02]\n\
                [[obstacle]]\nshape = \"sphere\"\nradius = 0.015\ncenter = [0.13, 0.05, 0.02]\n\
                [[obstacle.keyframe]]\ntime = 0.0\nposition = [0.13, 0.05, 0.02]\n\
                [[obstacle.keyframe]]\ntime = 0.1\nposition = [0.1, 0.05, 0.02]\n\
                [time]\nframes = 2\n";
    let path = write_scene(&dir, "shapes.toml", &format!("{OBSTACLE_HEAD}{tail}"));
    let out = dir.path().join("out");
    let o = surge(&[
        "run",
        path.to_str().expect("utf-8 path"),
        "--out",
        out.to_str().expect("utf-8 path"),
        "--backend",
        "gpu",
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let stats = fs::read_to_string(out.join("stats.jsonl")).expect("stats");
    assert_eq!(stats.lines().count(), 3, "{stats}");
    for row in stats.lines() {
        assert!(row.contains("\"particles_in_solid\":0,"), "{row}");
    }
    assert!(out.join(frame_name(2)).exists());
    // Every GPU solver has the face weights: Jacobi too.
    let path = write_scene(
        &dir,
        "jacobi.toml",
        &format!("{OBSTACLE_HEAD}{tail}[solver]\npressure = \"jacobi\"\n"),
    );
    let out = dir.path().join("jacobi");
    let o = surge(&[
        "run",
        path.to_str().expect("utf-8 path"),
        "--out",
        out.to_str().expect("utf-8 path"),
        "--backend",
        "gpu",
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let stats = fs::read_to_string(out.join("stats.jsonl")).expect("stats");
    for row in stats.lines() {
        assert!(row.contains("\"particles_in_solid\":0,"), "{row}");
    }
}

/// The shipped obstacle example validates.
#[test]
fn obstacle_example_scene_checks() {
    let o = surge(&["check", "examples/scenes/dam_break_obstacle.toml"]);
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
}

/// The shipped faucet: emitted and drained particles in stats.jsonl, frames of varying size that
/// match the rows, on `--backend cpu` and `--backend gpu` (lavapipe in CI) alike, with the same
/// particle counts.
#[test]
fn faucet_example_fills_and_drains_on_both_backends() {
    let dir = TestDir::new("cli-test", "faucet");
    let scene = "examples/scenes/faucet.toml";
    let o = surge(&["check", scene]);
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    assert!(text(&o.stdout).contains(", capacity "), "{}", describe(&o));
    let gpu = !gpu_skipped();
    let mut counts = Vec::new();
    for backend in ["cpu", "gpu"].into_iter().filter(|b| gpu || *b == "cpu") {
        let out = dir.path().join(format!("out-{backend}"));
        let out_arg = out.to_str().expect("utf-8");
        let o = surge(&[
            "run",
            scene,
            "--out",
            out_arg,
            "--quiet",
            "--frames",
            "2",
            "--backend",
            backend,
        ]);
        assert_eq!(o.status.code(), Some(0), "{backend}: {}", describe(&o));
        if backend == "gpu" {
            assert!(
                text(&o.stderr).contains("backend: gpu on "),
                "{}",
                describe(&o)
            );
        }
        let stats = fs::read_to_string(out.join("stats.jsonl")).expect("stats.jsonl");
        let rows: Vec<serde_json::Value> = stats
            .lines()
            .map(|l| serde_json::from_str(l).expect("one JSON object per line"))
            .collect();
        assert_eq!(rows.len(), 3, "{stats}");
        let count = |r: &serde_json::Value, k: &str| r[k].as_u64().expect(k);
        for (frame, row) in rows.iter().enumerate() {
            let ply = surge_io::read_ply(&out.join(frame_name(frame as u32))).expect("frame");
            assert_eq!(
                ply.positions.len() as u64,
                count(row, "particles"),
                "{backend}: {row}"
            );
            if frame > 0 {
                let prev = count(&rows[frame - 1], "particles");
                assert!(count(row, "particles_emitted") > 0, "{backend}: {row}");
                assert!(count(row, "particles_removed") > 0, "{backend}: {row}");
                assert_eq!(
                    count(row, "particles"),
                    prev + count(row, "particles_emitted") - count(row, "particles_removed"),
                    "{backend}: {row}"
                );
            }
        }
        counts.push(
            rows.iter()
                .map(|r| count(r, "particles"))
                .collect::<Vec<_>>(),
        );
    }
    assert!(counts.windows(2).all(|w| w[0] == w[1]), "{counts:?}");
}

/// A full particle capacity stops the run with exit 1, naming the key, its value and the frame;
/// the frames written before stay.
#[test]
fn full_particle_capacity_exits_1_naming_the_key() {
    let dir = TestDir::new("cli-test", "full");
    let tiny = TINY.replace(
        "kernel = \"linear\"\n",
        "kernel = \"linear\"\nmax_particles = 1200\n",
    );
    let scene = write_scene(
        &dir,
        "full.toml",
        &format!(
            "{tiny}[[emitter]]\nmin = [0.08, 0.05, 0.01]\nmax = [0.10, 0.07, 0.03]\nvelocity = [0.0, -1.0, 0.0]\n"
        ),
    );
    let out = dir.path().join("out");
    let o = surge(&[
        "run",
        scene.to_str().expect("utf-8"),
        "--out",
        out.to_str().expect("utf-8"),
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", describe(&o));
    let stderr = text(&o.stderr);
    assert!(
        stderr.contains("solver.max_particles = 1200 is full at frame "),
        "{}",
        describe(&o)
    );
    assert!(!stderr.contains("panicked"), "{}", describe(&o));
    assert!(surge_io::read_ply(&out.join(frame_name(0))).is_ok());
}
