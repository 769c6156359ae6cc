//! `examples/viewer.rs` runs in a window under Xvfb and is driven with real key presses and mouse
//! drags (`xdotool`): it presents frames, pauses on Space, advances exactly one frame on S,
//! restarts at frame 0 on R and quits cleanly (exit 0) on Q; in its surface mode (key 2) it draws
//! water where its particle mode (key 1) draws particles (screenshots of one paused frame, key P),
//! and a right-drag moves the sphere obstacle through the pool and stirs it. Needs `Xvfb` and
//! `xdotool` (`scripts/test` installs them); like the adapter, a missing display server is a
//! failure, skipped only with `SURGE_SKIP_GPU_TESTS=1`.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant};

mod common;
use common::{TestDir, gpu_skipped, write_scene};

/// How long the viewer may take to answer one step of the script (lavapipe compiles every pipeline
/// at start and again at reset).
const PATIENCE: Duration = Duration::from_secs(60);

/// A tiny dam break: 16 × 8 × 4 cells, 1120 particles.
const SCENE: &str = r#"
[domain]
size = [0.32, 0.16, 0.08]
cell_size = 0.02

[time]
fps = 30
frames = 1000

[[fluid]]
min = [0.0, 0.0, 0.0]
max = [0.1, 0.14, 0.08]
"#;

/// Kills the child (Xvfb or a viewer left running by a failed assertion) when the test ends.
struct Reap(Child);

impl Drop for Reap {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// `tool` from `PATH`, or a failure saying how to install it.
fn require(tool: &str) -> PathBuf {
    std::env::var_os("PATH")
        .iter()
        .flat_map(std::env::split_paths)
        .map(|dir| dir.join(tool))
        .find(|p| p.is_file())
        .unwrap_or_else(|| {
            panic!(
                "`{tool}` not found: the viewer test needs a display server and key presses \
                 (on Debian/Ubuntu: apt-get install xvfb xdotool; scripts/test does it), \
                 or set SURGE_SKIP_GPU_TESTS=1"
            )
        })
}

/// Builds the example with the profile of this test binary and returns its path.
fn build_viewer() -> PathBuf {
    let exe = std::env::current_exe().expect("test binary path");
    // target/<profile>/deps/viewer-<hash>
    let profile = exe
        .parent()
        .and_then(Path::parent)
        .and_then(Path::file_name)
        .and_then(|n| n.to_str())
        .expect("target/<profile> above the test binary");
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let mut build = Command::new(cargo);
    // `--workspace` resolves features as `cargo test --workspace` does, so inside the test suite
    // this reuses the example and dependencies it already built instead of rebuilding them with
    // the root package's own feature set (79 s of a CI run).
    build.args([
        "build",
        "--workspace",
        "--example",
        "viewer",
        "--message-format=json-render-diagnostics",
    ]);
    match profile {
        "debug" => {}
        "release" => {
            build.arg("--release");
        }
        other => {
            build.args(["--profile", other]);
        }
    }
    let out = build.stderr(Stdio::inherit()).output().expect("cargo runs");
    assert!(out.status.success(), "cargo build --example viewer failed");
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|m| m["reason"] == "compiler-artifact" && m["target"]["name"] == "viewer")
        .find_map(|m| m["executable"].as_str().map(PathBuf::from))
        .expect("cargo names the viewer's executable")
}

/// Starts Xvfb on a display it picks itself (`-displayfd`) and returns it with its number.
fn start_xvfb() -> (Reap, String) {
    let mut xvfb = Command::new(require("Xvfb"))
        .args([
            "-displayfd",
            "1",
            "-screen",
            "0",
            "640x480x24",
            "-nolisten",
            "tcp",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("Xvfb starts");
    let mut stdout = xvfb.stdout.take().expect("Xvfb's stdout");
    let xvfb = Reap(xvfb);
    let mut number = String::new();
    let mut byte = [0u8];
    while stdout.read(&mut byte).expect("Xvfb's display number") == 1 && byte[0] != b'\n' {
        number.push(char::from(byte[0]));
    }
    assert!(
        !number.is_empty() && number.chars().all(|c| c.is_ascii_digit()),
        "Xvfb did not report a display (got {number:?})"
    );
    (xvfb, format!(":{number}"))
}

/// Waits for a line of the viewer's stdout that `wanted` accepts; returns what `wanted` made of it.
fn wait_for<T>(lines: &Receiver<String>, what: &str, wanted: impl Fn(&str) -> Option<T>) -> T {
    let deadline = Instant::now() + PATIENCE;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match lines.recv_timeout(left) {
            Ok(line) => {
                if let Some(v) = wanted(&line) {
                    return v;
                }
            }
            Err(e) => panic!("the viewer never printed {what} ({e})"),
        }
    }
}

/// The number after `prefix` at the start of `line`.
fn number_after(line: &str, prefix: &str) -> Option<u64> {
    line.strip_prefix(prefix)?
        .split(|c: char| !c.is_ascii_digit())
        .next()?
        .parse()
        .ok()
}

/// A running viewer under its own Xvfb: its stdout lines, key presses and mouse input through
/// XTEST (`xdotool`), and the wait for its exit.
struct Session {
    _xvfb: Reap,
    child: Reap,
    display: String,
    xdotool: PathBuf,
    /// The viewer's window id (the only window: there is no window manager).
    window: String,
    lines: Receiver<String>,
    reader: std::thread::JoinHandle<()>,
}

impl Session {
    /// Starts the viewer on `scene` with `args` in a 320 × 200 window.
    fn start(scene: &Path, args: &[&std::ffi::OsStr]) -> Self {
        let xdotool = require("xdotool");
        let viewer = build_viewer();
        let (xvfb, display) = start_xvfb();
        let mut child = Command::new(&viewer)
            .arg(scene)
            .args(["--width", "320", "--height", "200"])
            .args(args)
            .env("DISPLAY", &display)
            .env_remove("WAYLAND_DISPLAY")
            .stdout(Stdio::piped())
            .spawn()
            .expect("the viewer starts");
        let stdout = child.stdout.take().expect("the viewer's stdout");
        let child = Reap(child);
        let (tx, lines) = channel();
        let reader = std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                eprintln!("viewer> {line}");
                let _ = tx.send(line);
            }
        });
        let out = Command::new(&xdotool)
            .env("DISPLAY", &display)
            .args(["search", "--sync", "--name", "^Surge viewer"])
            .output()
            .expect("xdotool runs");
        let window = String::from_utf8_lossy(&out.stdout)
            .lines()
            .next()
            .expect("xdotool finds the viewer's window")
            .to_owned();
        Self {
            _xvfb: xvfb,
            child,
            display,
            xdotool,
            window,
            lines,
            reader,
        }
    }

    fn xdotool(&self, args: &[&str]) {
        let ok = Command::new(&self.xdotool)
            .env("DISPLAY", &self.display)
            .args(args)
            .status()
            .expect("xdotool runs")
            .success();
        assert!(ok, "xdotool {args:?} failed");
    }

    /// Focuses the viewer's window, then presses the key through XTEST, as a keyboard would (a
    /// separate call: `key` after `search` in one call would send the window a synthetic event
    /// instead).
    fn key(&self, name: &str) {
        self.xdotool(&["windowfocus", "--sync", &self.window]);
        self.xdotool(&["key", name]);
    }

    /// Moves the pointer to pixel (`x`, `y`) of the window.
    fn pointer(&self, x: i64, y: i64) {
        let (x, y) = (x.to_string(), y.to_string());
        self.xdotool(&["mousemove", "--window", &self.window, &x, &y]);
    }

    /// Waits for a line that `wanted` accepts (see [`wait_for`]).
    fn wait_for<T>(&self, what: &str, wanted: impl Fn(&str) -> Option<T>) -> T {
        wait_for(&self.lines, what, wanted)
    }

    /// Quits with Q and checks the viewer exits 0 after its summary line; returns the frames it
    /// says it presented.
    fn quit(mut self) -> u64 {
        self.key("q");
        let total = self.wait_for("the quit summary", |l| {
            number_after(l, "viewer: quit after presenting ")
        });
        let deadline = Instant::now() + PATIENCE;
        let status = loop {
            if let Some(status) = self.child.0.try_wait().expect("wait for the viewer") {
                break status;
            }
            assert!(Instant::now() < deadline, "the viewer did not exit after Q");
            std::thread::sleep(Duration::from_millis(50));
        };
        assert!(status.success(), "the viewer exited with {status}");
        self.reader.join().expect("stdout reader");
        total
    }
}

#[test]
fn viewer_renders_under_xvfb_and_obeys_real_keys() {
    if gpu_skipped() {
        return;
    }
    let dir = TestDir::new("viewer", "keys");
    let scene = write_scene(&dir, "tiny.toml", SCENE);
    let viewer = Session::start(&scene, &[]);

    // A few seconds of frames (the first at once, then one line every half second).
    let presented = viewer.wait_for("10 presented frames", |l| {
        number_after(l, "presented ").filter(|&n| n >= 10)
    });
    assert!(presented >= 10);

    viewer.key("space");
    let paused_at = viewer.wait_for("the pause", |l| number_after(l, "key: paused at frame "));
    assert!(paused_at > 0, "frames advanced before the pause");
    viewer.key("s");
    let stepped = viewer.wait_for("the single step", |l| {
        number_after(l, "key: stepped to frame ")
    });
    assert_eq!(stepped, paused_at + 1, "S advances exactly one frame");
    viewer.key("r");
    let reset = viewer.wait_for("the reset", |l| number_after(l, "key: reset to frame "));
    assert_eq!(reset, 0);
    let total = viewer.quit();
    assert!(total >= presented, "{total} frames presented in all");
}

/// A pool with a sphere in it, half under the surface: 24 × 12 × 8 cells, 8985 particles.
const POOL: &str = r#"
[domain]
size = [0.24, 0.12, 0.08]
cell_size = 0.01

[time]
fps = 30
frames = 1000

[[fluid]]
min = [0.0, 0.0, 0.0]
max = [0.24, 0.06, 0.08]

[[obstacle]]
shape = "sphere"
radius = 0.02
center = [0.08, 0.05, 0.04]
"#;

/// The viewer's pixels that show liquid: particles (blue, shaded) or water (blue-green, paler
/// where a thin layer shows the floor through), not the grey floor (its blue is below its red)
/// and edges, the orange obstacle or the near-black background.
fn liquid(pixel: &image::Rgba<u8>) -> bool {
    let [r, _, b, _] = pixel.0.map(i32::from);
    b >= r + 20 && b >= 80
}

/// The obstacle's orange: red well above blue.
fn orange(pixel: &image::Rgba<u8>) -> bool {
    let [r, g, b, _] = pixel.0.map(i32::from);
    r >= b + 60 && r >= g
}

/// The mask `keep` makes of the PNG at `path`.
fn mask(path: &Path, keep: fn(&image::Rgba<u8>) -> bool) -> Vec<bool> {
    image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgba8()
        .pixels()
        .map(keep)
        .collect()
}

/// The first number in `text` (digits, sign, point, exponent).
fn first_number(text: &str) -> Option<f64> {
    let start = text.find(|c: char| c.is_ascii_digit() || c == '-')?;
    let end = text[start..]
        .find(|c: char| !(c.is_ascii_digit() || "-+.e".contains(c)))
        .map_or(text.len(), |e| start + e);
    text[start..end].parse().ok()
}

#[test]
fn surface_mode_covers_the_particles_and_a_right_drag_stirs_the_pool() {
    if gpu_skipped() {
        return;
    }
    let dir = TestDir::new("viewer", "surface");
    let scene = write_scene(&dir, "pool.toml", POOL);
    let shots = dir.path().join("shots");
    std::fs::create_dir_all(&shots).expect("screenshot directory");
    let viewer = Session::start(&scene, &["--screenshot-dir".as_ref(), shots.as_os_str()]);

    // Where the sphere is on the screen, as the viewer reports it.
    let (sphere_x, sphere_y, centre_x) = viewer.wait_for("the sphere's pixel", |l| {
        let rest = l.strip_prefix("obstacle 0: sphere")?;
        let at = rest.split(" at (").nth(1)?;
        let pixel = rest.split("pixel (").nth(1)?;
        let mut p = pixel.trim_end_matches(')').split(", ");
        let x: f64 = p.next()?.parse().ok()?;
        let y: f64 = p.next()?.parse().ok()?;
        Some((x, y, first_number(at)?))
    });
    viewer.wait_for("3 presented frames", |l| {
        number_after(l, "presented ").filter(|&n| n >= 3)
    });

    // One paused frame, drawn as particles and as the surface.
    viewer.key("space");
    viewer.wait_for("the pause", |l| number_after(l, "key: paused at frame "));
    let shot = |mode_key: &str, mode: &str| {
        viewer.key(mode_key);
        viewer.wait_for("the mode", |l| {
            (l == format!("key: mode {mode}")).then_some(())
        });
        viewer.key("p");
        viewer.wait_for("the screenshot", |l| {
            let (path, what) = l.strip_prefix("screenshot: ")?.split_once(" (mode ")?;
            what.starts_with(&format!("{mode},"))
                .then(|| PathBuf::from(path))
        })
    };
    let particles = shot("1", "particles");
    let surface = shot("2", "surface");
    let p = mask(&particles, liquid);
    let w = mask(&surface, liquid);
    let (np, nw) = (
        p.iter().filter(|&&b| b).count(),
        w.iter().filter(|&&b| b).count(),
    );
    let both = p.iter().zip(&w).filter(|(a, b)| **a && **b).count();
    let overlap = both as f64 / np.max(1) as f64;
    eprintln!(
        "liquid pixels: particles {np}, surface {nw}, the particles' covered by water {:.1} %",
        100.0 * overlap
    );
    assert!(np > 2000, "the particle mode drew only {np} liquid pixels");
    assert!(
        overlap >= 0.8,
        "the surface covers {:.1} % of the particles' pixels",
        100.0 * overlap
    );
    assert!(
        (nw as f64) < 1.5 * np as f64,
        "the surface ({nw} pixels) spreads far beyond the particles ({np})"
    );
    // The sphere is drawn (orange) in both, where the viewer says it is.
    let width = 320usize;
    for (path, name) in [(&particles, "particles"), (&surface, "surface")] {
        let o = mask(path, orange);
        let near = (-6i64..=6)
            .flat_map(|dy| (-6i64..=6).map(move |dx| (dx, dy)))
            .filter(|(dx, dy)| {
                let (x, y) = (sphere_x as i64 + dx, sphere_y as i64 + dy);
                o[y as usize * width + x as usize]
            })
            .count();
        assert!(
            near > 20,
            "{name}: {near} obstacle pixels around the sphere's centre"
        );
    }

    // Running again: the pool is still; a right-drag moves the sphere along +x and stirs it.
    viewer.key("space");
    let speed = |l: &str| {
        l.starts_with("presented ")
            .then(|| first_number(l.split("max speed ").nth(1)?))?
    };
    let calm = viewer.wait_for("a frame after the pause", speed);
    assert!(calm < 1e-3, "the pool moves at {calm} m/s before the drag");
    viewer.xdotool(&["windowfocus", "--sync", &viewer.window]);
    let (x0, y0) = (sphere_x.round() as i64, sphere_y.round() as i64);
    viewer.pointer(x0, y0);
    viewer.xdotool(&["mousedown", "3"]);
    viewer.wait_for("the grab", |l| {
        l.starts_with("drag: grabbed obstacle 0").then_some(())
    });
    for step in 1..=12 {
        viewer.pointer(x0 + 5 * step, y0);
        std::thread::sleep(Duration::from_millis(150));
    }
    let moved_to = viewer.wait_for("the sphere moved 1 cm", |l| {
        let x = first_number(l.strip_prefix("drag: obstacle 0 to (")?)?;
        (x > centre_x + 0.01).then_some(x)
    });
    viewer.xdotool(&["mouseup", "3"]);
    viewer.wait_for("the release", |l| (l == "drag: released").then_some(()));
    let stirred = viewer.wait_for("the stirred pool", |l| speed(l).filter(|&v| v > 0.05));
    eprintln!("sphere dragged to x = {moved_to:.4} m: the liquid moves at {stirred:.3} m/s");
    viewer.quit();
}
