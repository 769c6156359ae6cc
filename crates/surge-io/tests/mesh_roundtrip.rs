//! OBJ and PLY meshes read back by independent readers (`tobj`, `ply-rs-bw`, which this project
//! never uses to write): the same vertex and face counts, positions, normals and indices.

use std::path::PathBuf;

use glam::Vec3;
use ply_rs_bw::parser::Parser;
use ply_rs_bw::ply::{DefaultElement, Property};
use surge_io::surface::{LevelSet, Mesh, march};
use surge_io::{MeshFormat, write_mesh};

struct TempFile(PathBuf);

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

fn temp(name: &str) -> TempFile {
    TempFile(std::env::temp_dir().join(format!("surge-mesh-rt-{}-{name}", std::process::id())))
}

/// A small closed mesh: a sphere of radius 0.3 on 16³ nodes.
fn sphere() -> Mesh {
    let c = Vec3::splat(0.5);
    let mesh = march(&LevelSet::from_fn(Vec3::ZERO, 1.0 / 15.0, [16; 3], |x| {
        (x - c).length() - 0.3
    }));
    assert!(mesh.triangles.len() > 100);
    mesh
}

#[test]
fn obj_reads_back_through_tobj() {
    let mesh = sphere();
    let file = temp("sphere.obj");
    write_mesh(&file.0, &mesh, MeshFormat::Obj, "surge test\nsecond line").expect("write");
    let options = tobj::LoadOptions {
        single_index: true,
        triangulate: false,
        ..Default::default()
    };
    let (models, _) = tobj::load_obj(&file.0, &options).expect("tobj reads it");
    assert_eq!(models.len(), 1);
    let m = &models[0].mesh;
    assert_eq!(m.positions.len(), 3 * mesh.positions.len());
    assert_eq!(m.normals.len(), 3 * mesh.normals.len());
    assert_eq!(m.indices.len(), 3 * mesh.triangles.len());
    // tobj renumbers vertices in the order faces first use them: compare corner by corner.
    let at = |v: &[f32], i: u32| Vec3::from_slice(&v[3 * i as usize..3 * i as usize + 3]);
    let corners = mesh.triangles.iter().flatten();
    for (&ours, &theirs) in corners.zip(&m.indices) {
        assert_eq!(at(&m.positions, theirs), mesh.positions[ours as usize]);
        assert_eq!(at(&m.normals, theirs), mesh.normals[ours as usize]);
    }
}

#[test]
fn ply_reads_back_through_ply_rs() {
    let mesh = sphere();
    let file = temp("sphere.ply");
    write_mesh(&file.0, &mesh, MeshFormat::Ply, "surge test").expect("write");
    let mut reader = std::fs::File::open(&file.0).expect("open");
    let ply = Parser::<DefaultElement>::new()
        .read_ply(&mut reader)
        .expect("ply-rs reads it");
    let vertices = &ply.payload["vertex"];
    let faces = &ply.payload["face"];
    assert_eq!(vertices.len(), mesh.positions.len());
    assert_eq!(faces.len(), mesh.triangles.len());
    let float = |e: &DefaultElement, key: &str| match e.get(key) {
        Some(Property::Float(v)) => *v,
        other => panic!("{key}: {other:?}"),
    };
    for ((v, p), n) in vertices.iter().zip(&mesh.positions).zip(&mesh.normals) {
        assert_eq!([float(v, "x"), float(v, "y"), float(v, "z")], p.to_array());
        assert_eq!(
            [float(v, "nx"), float(v, "ny"), float(v, "nz")],
            n.to_array()
        );
    }
    for (f, t) in faces.iter().zip(&mesh.triangles) {
        match f.get("vertex_indices") {
            Some(Property::ListInt(ix)) => {
                assert_eq!(ix, &t.map(|i| i as i32).to_vec());
            }
            other => panic!("vertex_indices: {other:?}"),
        }
    }
}
