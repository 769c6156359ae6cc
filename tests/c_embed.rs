//! `examples/c/embed.c` runs as a test: compiled with the system C compiler against
//! `crates/surge-capi/include/surge.h`, linked with `libsurge_capi` and `-lvulkan`, run on a small
//! scene. Its frame statistics equal the CLI's (`surge run --backend gpu`, stats.jsonl) field for
//! field (wall times aside), its `vkCmdCopyBuffer` of Surge's buffers equals
//! `surge_simulation_read_particles`, the first frame on a device Surge creates itself equals the
//! one on the app's, and each bad input gives the expected status and message while the process
//! goes on to exit 0.

mod common;
use common::{TestDir, gpu_skipped, surge, text};

use std::path::{Path, PathBuf};
use std::process::Command;

const FRAMES: u32 = 2;

/// The statistics that do not depend on the run (all but the wall times), as both print them.
const DETERMINISTIC: [&str; 10] = [
    "frame",
    "substeps",
    "time",
    "particles",
    "max_speed",
    "max_divergence",
    "pressure_iterations",
    "pressure_residual",
    "pressure_unconverged",
    "particles_in_solid",
];

/// The number after `"key":` in a flat JSON object, parsed by Rust's correctly rounded float
/// parser (the C side prints 17 significant digits, which name one double exactly).
fn number(json: &str, key: &str) -> f64 {
    let tag = format!("\"{key}\":");
    let at = json
        .find(&tag)
        .unwrap_or_else(|| panic!("no {key} in {json}"))
        + tag.len();
    let rest = &json[at..];
    let end = rest.find([',', '}']).unwrap_or(rest.len());
    rest[..end]
        .parse()
        .unwrap_or_else(|e| panic!("{key}: {:?}: {e}", &rest[..end]))
}

/// Where cargo put `libsurge_capi.so` for this test: the dev-dependency on `surge-capi` makes it
/// build the library, every crate type of it, into the directory of the test binary itself
/// (`target/release/deps`), fresh whenever the test is (the copy in `target/release/` is only
/// refreshed by a build of `surge-capi` itself).
fn artifacts() -> PathBuf {
    std::env::current_exe()
        .expect("the test binary's path")
        .parent()
        .expect("its directory")
        .to_owned()
}

#[test]
fn the_c_example_matches_the_cli_and_refuses_bad_input() {
    if gpu_skipped() {
        return;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let lib_dir = artifacts();
    assert!(
        lib_dir.join("libsurge_capi.so").is_file(),
        "no libsurge_capi.so in {}",
        lib_dir.display()
    );
    let dir = TestDir::new("c-embed", "run");
    let scene = dir.path().join("scene.toml");
    std::fs::write(&scene, common::small_dam_break(FRAMES, "")).expect("write the scene");

    let compiler = std::env::var("CC").unwrap_or_else(|_| "gcc".into());
    let exe = dir.path().join("embed");
    let built = Command::new(&compiler)
        .args(["-std=c11", "-Wall", "-Wextra", "-Werror", "-O1"])
        .arg(root.join("examples/c/embed.c"))
        .arg("-I")
        .arg(root.join("crates/surge-capi/include"))
        .arg("-L")
        .arg(&lib_dir)
        .args(["-lsurge_capi", "-lvulkan", "-lm"])
        .arg(format!("-Wl,-rpath,{}", lib_dir.display()))
        .arg("-o")
        .arg(&exe)
        .output()
        .unwrap_or_else(|e| {
            panic!("cannot run the C compiler `{compiler}` ({e}): install gcc and libvulkan-dev")
        });
    assert!(
        built.status.success(),
        "compiling examples/c/embed.c failed (needs gcc and libvulkan-dev):\n{}",
        text(&built.stderr)
    );
    // cargo test's LD_LIBRARY_PATH lists target/release before the rpath is consulted, and the
    // copy of the library there is only as fresh as the last build of surge-capi itself: point
    // the loader at this test's own build (a stale copy once ran the C side on older code).
    let run = Command::new(&exe)
        .env("LD_LIBRARY_PATH", &lib_dir)
        .arg(&scene)
        .arg(FRAMES.to_string())
        .output()
        .expect("run the C example");
    let stdout = text(&run.stdout);
    assert!(
        run.status.success(),
        "the C example failed ({}):\n{stdout}\n{}",
        run.status,
        text(&run.stderr)
    );

    // Its statistics, frame by frame, against the CLI's on the same scene.
    let c_stats: Vec<&str> = stdout
        .lines()
        .filter_map(|l| l.strip_prefix("stats "))
        .collect();
    assert_eq!(c_stats.len(), FRAMES as usize + 1, "{stdout}");
    let out = dir.path().join("cli");
    let cli = surge(&[
        "run",
        scene.to_str().expect("UTF-8 path"),
        "--backend",
        "gpu",
        "--frames",
        &FRAMES.to_string(),
        "--no-frames",
        "--quiet",
        "--out",
        out.to_str().expect("UTF-8 path"),
    ]);
    assert!(cli.status.success(), "{}", text(&cli.stderr));
    let jsonl = std::fs::read_to_string(out.join("stats.jsonl")).expect("stats.jsonl");
    let cli_stats: Vec<&str> = jsonl.lines().collect();
    assert_eq!(cli_stats.len(), c_stats.len());
    for (c, cli) in c_stats.iter().zip(&cli_stats) {
        for key in DETERMINISTIC {
            let (a, b) = (number(c, key), number(cli, key));
            assert!(a == b, "{key} = {a} (C), {b} (CLI): {c}");
        }
    }
    assert_eq!(number(c_stats[FRAMES as usize], "particles"), 1152.0);
    assert_eq!(number(c_stats[FRAMES as usize], "frame"), f64::from(FRAMES));

    // The first frame again, on a device Surge created itself: the same statistics.
    let own = stdout
        .lines()
        .find_map(|l| l.strip_prefix("own stats "))
        .unwrap_or_else(|| panic!("no `own stats` line in:\n{stdout}"));
    for key in DETERMINISTIC {
        let (a, b) = (number(own, key), number(c_stats[1], key));
        assert!(a == b, "{key} = {a} (Surge's device), {b} (the app's)");
    }
    // The scene with a box moved from code ran its frame with no particle inside the box.
    let moved = stdout
        .lines()
        .find_map(|l| l.strip_prefix("moved stats "))
        .unwrap_or_else(|| panic!("no `moved stats` line in:\n{stdout}"));
    assert_eq!(number(moved, "frame"), 1.0, "{moved}");
    assert_eq!(number(moved, "particles_in_solid"), 0.0, "{moved}");
    assert!(number(moved, "max_speed").is_finite(), "{moved}");
    let line = |prefix: &str| {
        stdout
            .lines()
            .find(|l| l.starts_with(prefix))
            .unwrap_or_else(|| panic!("no `{prefix}` line in:\n{stdout}"))
            .to_owned()
    };
    assert_eq!(line("particles "), "particles 1152 chunks 1");
    assert_eq!(line("nan "), "nan 0");
    assert_eq!(line("copy: "), "copy: equal");
    // Each bad input: its status (surge.h's numbers) and message.
    let expected = [
        ("null-scene", 1, "scene_path is a null pointer"),
        ("null-out", 1, "simulation is a null pointer"),
        ("null-device", 1, "device is a null pointer"),
        (
            "malformed-toml",
            3,
            "<scene_toml>:1:8: domain: unclosed table",
        ),
        ("bad-utf8", 2, "scene_toml is not valid UTF-8"),
        (
            "no-obstacle",
            7,
            "cannot move obstacle 7: the scene has 0 obstacles",
        ),
        (
            "too-small",
            6,
            "capacity holds 1 particles but the simulation has 1152",
        ),
        (
            "no-chunk",
            7,
            "particle chunk 1 does not exist: the simulation has 1",
        ),
        ("destroyed-step", 5, "no live simulation has the handle"),
        ("destroyed-destroy", 5, "no live simulation has the handle"),
        ("never-created", 5, "no live simulation has the handle 0"),
        (
            "missing-feature",
            4,
            "the device was created without the Vulkan feature robustBufferAccess, which Surge needs",
        ),
    ];
    for (name, status, message) in expected {
        let l = line(&format!("bad: {name} "));
        let rest = l
            .strip_prefix(&format!("bad: {name} {status} "))
            .unwrap_or_else(|| panic!("{name}: expected status {status}: {l}"));
        assert!(rest.starts_with(message), "{name}: {rest:?}");
    }
    assert_eq!(line("done"), "done, 0 failures");
}
