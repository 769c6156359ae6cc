//! Helpers shared by the root integration tests (`mod common;` in each test file): the `surge`
//! binary, scratch directories, output formatting, scene files and frame comparisons.

// Each test file is its own crate and uses only some of these.
#![allow(
    dead_code,
    reason = "every test binary uses a different subset of the helpers"
)]

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicU32, Ordering};

/// A scratch directory under the system temp dir, removed on drop (read-only parts included).
pub struct TestDir(pub PathBuf);

impl TestDir {
    /// `surge-{prefix}-{pid}-{n}-{name}`, empty: `n` counts the directories of this test binary,
    /// so two tests of one binary never share one.
    pub fn new(prefix: &str, name: &str) -> Self {
        static NEXT: AtomicU32 = AtomicU32::new(0);
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let path =
            std::env::temp_dir().join(format!("surge-{prefix}-{}-{n}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&path);
        fs::create_dir_all(&path).expect("create test directory");
        Self(path)
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for TestDir {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl Drop for TestDir {
    fn drop(&mut self) {
        if fs::remove_dir_all(&self.0).is_err() {
            // A read-only directory made by a test must be writable again to be removed.
            let _ = Command::new("chmod")
                .arg("-R")
                .arg("u+w")
                .arg(&self.0)
                .status();
            let _ = fs::remove_dir_all(&self.0);
        }
    }
}

/// The `surge` binary of this build, run in the package root.
pub fn surge_command() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_surge"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

/// Runs `surge ARGS` to completion and captures its output.
pub fn surge(args: &[&str]) -> Output {
    surge_env(args, &[])
}

/// Runs `surge ARGS` with the extra environment variables `env` and captures its output.
pub fn surge_env(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = surge_command();
    c.args(args);
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run the surge binary")
}

/// Bytes as (lossy) UTF-8 text.
pub fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// The process's standard error as text.
pub fn stderr(o: &Output) -> String {
    text(&o.stderr)
}

/// Exit status, stdout and stderr, for assertion messages.
pub fn describe(o: &Output) -> String {
    format!(
        "status {:?}\n--- stdout\n{}\n--- stderr\n{}",
        o.status.code(),
        text(&o.stdout),
        text(&o.stderr)
    )
}

/// Whether `SURGE_SKIP_GPU_TESTS=1` asks to skip GPU tests (and says so when it does). Only this
/// skips them: a missing adapter is a failure.
pub fn gpu_skipped() -> bool {
    let skip = std::env::var("SURGE_SKIP_GPU_TESTS").is_ok_and(|v| v == "1");
    if skip {
        eprintln!("SURGE_SKIP_GPU_TESTS=1: skipping the GPU part");
    }
    skip
}

/// A small dam break: 16 × 8 × 4 cells of 1 cm, a 6 × 6 × 4-cell column (1152 particles), 30 fps
/// for `frames` frames, with `tables` (TOML lines, each ending in a line break) before `[[fluid]]`.
pub fn small_dam_break(frames: u32, tables: &str) -> String {
    format!(
        "[domain]\nsize = [0.16, 0.08, 0.04]\ncell_size = 0.01\n[time]\nfps = 30\nframes = {frames}\n\
         {tables}[[fluid]]\nmin = [0.0, 0.0, 0.0]\nmax = [0.06, 0.06, 0.04]\n"
    )
}

/// Writes `contents` to `dir/name` and returns that path.
pub fn write_scene(dir: impl AsRef<Path>, name: &str, contents: &str) -> PathBuf {
    let path = dir.as_ref().join(name);
    fs::write(&path, contents).expect("write scene");
    path
}

/// The particle file name of `frame`: `frame_000007.ply`.
pub fn frame_name(frame: u32) -> String {
    format!("frame_{frame:06}.ply")
}

/// Every frame of `frames` exists in `a` and `b` has the same bytes.
pub fn assert_same_frames(a: &Path, b: &Path, frames: impl IntoIterator<Item = u32>) {
    for f in frames {
        let name = frame_name(f);
        let (x, y) = (fs::read(a.join(&name)).ok(), fs::read(b.join(&name)).ok());
        assert!(x.is_some(), "{name} missing from {}", a.display());
        assert!(
            x == y,
            "{name} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}
