//! Resource limits of the `surge` binary: `--max-memory` refuses what will not fit (exit 2, naming
//! the estimate and the budget), and a disk that fills up while writing a frame ends the run with
//! exit 1 and a clear message, leaving the earlier frames intact and no torn file.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A scratch directory removed on drop.
struct TestDir(PathBuf);

impl TestDir {
    fn new(name: &str) -> Self {
        let path =
            std::env::temp_dir().join(format!("surge-limits-test-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&path);
        fs::create_dir_all(&path).expect("create test directory");
        Self(path)
    }
}

impl Drop for TestDir {
    fn drop(&mut self) {
        let _ = fs::remove_dir_all(&self.0);
    }
}

/// 10 × 5 × 5 cells, a few hundred particles: a run of a few frames takes well under a second.
const TINY: &str = "[domain]\nsize = [0.1, 0.05, 0.05]\ncell_size = 0.01\n[time]\nfps = 30\nframes = 6\n[[fluid]]\nmin = [0.0, 0.0, 0.0]\nmax = [0.03, 0.03, 0.05]\n";

fn surge(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_surge"));
    c.args(args);
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run surge")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn scene_in(dir: &TestDir) -> String {
    let p = dir.0.join("tiny.toml");
    fs::write(&p, TINY).expect("write scene");
    p.to_string_lossy().into_owned()
}

#[test]
fn max_memory_below_the_estimate_is_refused_with_the_figures() {
    let dir = TestDir::new("maxmem");
    let scene = scene_in(&dir);
    for cmd in ["check", "run"] {
        let out = dir.0.join("out");
        let out = out.to_string_lossy();
        let mut args = vec![cmd, &scene, "--max-memory", "64K"];
        if cmd == "run" {
            args.extend(["--backend", "cpu", "--out", &out]);
        }
        let o = surge(&args, &[]);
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
    let o = surge(&["check", &scene, "--max-memory", "1G"], &[]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    // A malformed size is a usage error.
    let o = surge(&["check", &scene, "--max-memory", "4X"], &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("not a size"), "{}", stderr(&o));
}

#[test]
fn disk_full_while_writing_a_frame_exits_1_and_tears_nothing() {
    let dir = TestDir::new("diskfull");
    let scene = scene_in(&dir);
    let out = dir.0.join("out");
    let o = surge(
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
