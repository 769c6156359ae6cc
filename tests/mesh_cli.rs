//! `surge run --mesh` and `surge mesh DIR` against their contract: a closed mesh beside each frame,
//! the same mesh either way, exit code 2 with the file named for bad input.

use std::fs;
use std::path::PathBuf;

use surge_io::read_mesh;

mod common;
use common::{TestDir, gpu_skipped, small_dam_break, stderr, surge, write_scene};

#[test]
fn run_mesh_and_surge_mesh_agree_and_meshes_are_closed() {
    let dir = TestDir::new("mesh-cli", "agree");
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
    let dir = TestDir::new("mesh-cli", "bad");
    let out = dir.0.to_str().expect("utf-8 path");
    let o = surge(&["mesh", out]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no frame_NNNNNN.ply"), "{}", stderr(&o));
    fs::write(dir.0.join("frame_000000.ply"), b"ply\nformat ascii 1.0\n").expect("write");
    let o = surge(&["mesh", out]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("frame_000000.ply"), "{}", stderr(&o));
}

/// A 16 × 8 × 4-cell tank with a 6 × 6 × 4-cell column (1152 particles), 2 frames: seconds on
/// lavapipe.
fn tiny() -> String {
    small_dam_break(2, "[solver]\nmax_iterations = 200\n")
}

/// Same vertex and face counts, volumes within 0.1 %, both closed (the GPU mesh is the CPU's to
/// float rounding).
fn assert_twins(gpu: &surge_io::surface::Mesh, cpu: &surge_io::surface::Mesh, what: &str) {
    assert_eq!(gpu.positions.len(), cpu.positions.len(), "{what}: vertices");
    assert_eq!(gpu.triangles.len(), cpu.triangles.len(), "{what}: faces");
    assert!(!cpu.triangles.is_empty(), "{what}: empty");
    assert!(
        gpu.topology().is_closed_manifold(),
        "{what}: {:?}",
        gpu.topology()
    );
    let (vg, vc) = (gpu.volume(), cpu.volume());
    assert!(
        vc > 0.0 && (vg - vc).abs() < 1e-3 * vc,
        "{what}: GPU volume {vg} vs CPU {vc}"
    );
}

/// `surge run --mesh --backend gpu` meshes on the GPU from the simulation's own particle buffer:
/// frame 0 (the seeded state, the same on both backends) matches the CPU backend's mesh, every
/// frame's mesh matches the CPU reconstruction of the GPU's own frame files, `--no-frames` still
/// writes the meshes, and `surge mesh --backend gpu` agrees with `surge mesh`.
#[test]
fn gpu_run_mesh_matches_the_cpu_reconstruction() {
    if gpu_skipped() {
        return;
    }
    let dir = TestDir::new("mesh-cli", "gpu");
    let scene = write_scene(dir.path(), "tiny.toml", &tiny());
    let scene = scene.to_str().expect("utf-8 path");
    let run = |backend: &str, name: &str, extra: &[&str]| {
        let out = dir.0.join(name);
        let mut args = vec![
            "run",
            scene,
            "--backend",
            backend,
            "--quiet",
            "--mesh",
            "--out",
            out.to_str().expect("utf-8 path"),
        ];
        args.extend(extra);
        let o = surge(&args);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        out
    };
    let mesh = |dir: &PathBuf, f: u32| {
        read_mesh(&dir.join(format!("mesh_{f:06}.obj"))).expect("mesh beside frame")
    };
    let gpu = run("gpu", "gpu", &[]);
    let cpu = run("cpu", "cpu", &[]);
    assert_twins(
        &mesh(&gpu, 0),
        &mesh(&cpu, 0),
        "frame 0, GPU vs CPU backend",
    );

    // The CPU reconstruction of the GPU run's frames (its own particles).
    let again = dir.0.join("again");
    fs::create_dir_all(&again).expect("mkdir");
    for f in 0..=2 {
        let name = format!("frame_{f:06}.ply");
        fs::copy(gpu.join(&name), again.join(&name)).expect("copy frame");
    }
    let o = surge(&["mesh", again.to_str().expect("utf-8 path")]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    for f in 0..=2 {
        assert_twins(&mesh(&gpu, f), &mesh(&again, f), &format!("frame {f}"));
    }
    // `surge mesh --backend gpu` on the same frames.
    let o = surge(&[
        "mesh",
        again.to_str().expect("utf-8 path"),
        "--backend",
        "gpu",
        "--format",
        "ply",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    for f in 0..=2 {
        let m = read_mesh(&again.join(format!("mesh_{f:06}.ply"))).expect("ply mesh");
        assert_twins(
            &m,
            &mesh(&again, f),
            &format!("surge mesh --backend gpu, frame {f}"),
        );
    }
    // Without frame files the GPU still meshes every frame (nothing is read back but meshes).
    let bare = run("gpu", "bare", &["--no-frames"]);
    assert!(!bare.join("frame_000000.ply").exists());
    for f in 0..=2 {
        assert_eq!(mesh(&bare, f), mesh(&gpu, f), "frame {f} with --no-frames");
    }
}
