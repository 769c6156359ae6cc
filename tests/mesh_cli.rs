//! `surge run --mesh` and `surge mesh DIR` against their contract: a closed mesh beside each frame,
//! the same mesh either way, exit code 2 with the file named for bad input.

use std::fs;
use std::path::PathBuf;
use std::process::{Command, Output};

use surge_io::read_mesh;

struct TestDir(PathBuf);

impl TestDir {
    fn new(name: &str) -> Self {
        let p = std::env::temp_dir().join(format!("surge-mesh-cli-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&p);
        fs::create_dir_all(&p).expect("mkdir");
        Self(p)
    }
}

impl Drop for TestDir {
    fn drop(&mut self) {
        let _ = fs::remove_dir_all(&self.0);
    }
}

fn surge(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_surge"))
        .args(args)
        .output()
        .expect("run surge")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn run_mesh_and_surge_mesh_agree_and_meshes_are_closed() {
    let dir = TestDir::new("agree");
    let out = dir.0.to_str().expect("utf-8 path");
    let o = surge(&[
        "run",
        "--backend",
        "cpu",
        "--frames",
        "1",
        "--quiet",
        "--mesh",
        "--out",
        out,
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let from_run: Vec<_> = (0..2)
        .map(|f| fs::read(dir.0.join(format!("mesh_{f:06}.obj"))).expect("mesh beside frame"))
        .collect();
    for f in 0..2 {
        let m = read_mesh(&dir.0.join(format!("mesh_{f:06}.obj"))).expect("readable");
        assert!(
            m.topology().is_closed_manifold(),
            "frame {f}: {:?}",
            m.topology()
        );
        // The dam break's 0.25 × 0.3 × 0.2 m column (it moves little in one frame).
        let rel = (m.volume() - 0.015).abs() / 0.015;
        assert!(rel < 0.05, "frame {f}: volume {}", m.volume());
    }
    // Re-meshing from the PLY frames alone (domain from their comments) gives the same bytes.
    for f in 0..2 {
        fs::remove_file(dir.0.join(format!("mesh_{f:06}.obj"))).expect("rm");
    }
    let o = surge(&["mesh", out]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    for (f, bytes) in from_run.iter().enumerate() {
        assert_eq!(
            &fs::read(dir.0.join(format!("mesh_{f:06}.obj"))).expect("mesh"),
            bytes
        );
    }
    let o = surge(&["mesh", out, "--format", "ply", "--resolution", "1"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let m = read_mesh(&dir.0.join("mesh_000001.ply")).expect("ply mesh");
    assert!(m.topology().is_closed_manifold());
}

#[test]
fn bad_directories_and_frames_exit_2_naming_the_file() {
    let dir = TestDir::new("bad");
    let out = dir.0.to_str().expect("utf-8 path");
    let o = surge(&["mesh", out]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no frame_NNNNNN.ply"), "{}", stderr(&o));
    fs::write(dir.0.join("frame_000000.ply"), b"ply\nformat ascii 1.0\n").expect("write");
    let o = surge(&["mesh", out]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("frame_000000.ply"), "{}", stderr(&o));
}
