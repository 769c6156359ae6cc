//! Surface reconstruction against analytic fields and the dam break: closed,
//! manifold, outward-oriented meshes whose enclosed volume matches the liquid.

use std::f64::consts::PI;

use glam::Vec3;
use surge_core::Scene;
use surge_cpu::CpuSimulation;
use surge_cpu::seed::seed_particles;
use surge_io::surface::{LevelSet, Mesh, SurfaceParams, march, mesh_particles};

/// `agreement`: the least mean cosine between face normals and vertex normals (∇φ); particle
/// level sets are noisier than analytic fields, and their wall caps meet the free surface at edges.
fn assert_closed_outward(mesh: &Mesh, euler: i64, agreement: f64) {
    let topo = mesh.topology();
    assert!(topo.is_closed_manifold(), "{topo:?}");
    assert_eq!(topo.euler_characteristic(), euler, "{topo:?}");
    assert_eq!(topo.vertices, mesh.positions.len(), "unused vertices");
    assert!(
        mesh.volume() > 0.0,
        "inward-wound mesh: volume {}",
        mesh.volume()
    );
    let agree = mesh.normal_agreement();
    assert!(
        agree > agreement,
        "vertex normals disagree with the winding: {agree}"
    );
}

/// 40³ nodes over the unit cube.
fn unit_grid(n: usize) -> (Vec3, f32, [usize; 3]) {
    (Vec3::ZERO, 1.0 / (n - 1) as f32, [n; 3])
}

#[test]
fn sphere_is_closed_outward_and_holds_its_volume() {
    let (origin, h, dims) = unit_grid(40);
    let (c, r) = (Vec3::splat(0.5), 0.35f32);
    let ls = LevelSet::from_fn(origin, h, dims, |x| (x - c).length() - r);
    let mesh = march(&ls);
    assert_closed_outward(&mesh, 2, 0.99);
    let exact = 4.0 / 3.0 * PI * f64::from(r).powi(3);
    let rel = (mesh.volume() - exact).abs() / exact;
    assert!(
        rel < 0.02,
        "volume {} vs 4/3 π r³ = {exact}: {rel:.4}",
        mesh.volume()
    );
    // Every vertex on the sphere (to the chord error) with a radial outward normal.
    for (p, n) in mesh.positions.iter().zip(&mesh.normals) {
        let d = *p - c;
        assert!(
            (d.length() - r).abs() < 0.5 * h,
            "vertex {p} off the sphere"
        );
        assert!(
            n.dot(d.normalize()) > 0.99,
            "normal {n} at {p} is not radial"
        );
    }
}

#[test]
fn torus_is_closed_with_genus_one() {
    let (origin, h, dims) = unit_grid(48);
    let (big, small) = (0.3f32, 0.12f32);
    let c = Vec3::splat(0.5);
    let ls = LevelSet::from_fn(origin, h, dims, |x| {
        let d = x - c;
        let q = (d.x * d.x + d.z * d.z).sqrt() - big;
        (q * q + d.y * d.y).sqrt() - small
    });
    let mesh = march(&ls);
    assert_closed_outward(&mesh, 0, 0.99);
    let exact = 2.0 * PI * PI * f64::from(big) * f64::from(small).powi(2);
    let rel = (mesh.volume() - exact).abs() / exact;
    assert!(
        rel < 0.03,
        "volume {} vs 2π²Rr² = {exact}: {rel:.4}",
        mesh.volume()
    );
}

#[test]
fn two_spheres_give_two_components_and_the_field_sign_decides_inside() {
    // Two separate balls: Euler characteristic 2 + 2; the same field negated is their complement,
    // wound the other way: the volume changes sign, so the sign convention decides the winding.
    let (origin, h, dims) = unit_grid(32);
    let a = Vec3::new(0.3, 0.5, 0.5);
    let b = Vec3::new(0.72, 0.5, 0.5);
    let ls = LevelSet::from_fn(origin, h, dims, |x| {
        ((x - a).length() - 0.15).min((x - b).length() - 0.15)
    });
    let mesh = march(&ls);
    assert_closed_outward(&mesh, 4, 0.99);
    let mut neg = ls.clone();
    neg.phi.iter_mut().for_each(|p| *p = -*p);
    let inverted = march(&neg);
    assert!(inverted.topology().is_closed_manifold());
    assert!(
        (inverted.volume() + mesh.volume()).abs() < 1e-6 * mesh.volume(),
        "{}",
        inverted.volume()
    );
}

fn particle_volume(scene: &Scene, particles: usize) -> f64 {
    particles as f64 * scene.domain.cell_size.powi(3) / f64::from(scene.solver.particles_per_cell)
}

fn domain(scene: &Scene) -> Vec3 {
    let [x, y, z] = scene.domain.size.map(|s| s as f32);
    Vec3::new(x, y, z)
}

fn params(scene: &Scene) -> SurfaceParams {
    SurfaceParams::for_grid(
        scene.domain.cell_size as f32,
        scene.solver.particles_per_cell,
        2,
    )
}

#[test]
fn dam_break_mesh_volume_matches_the_particles() {
    let scene = Scene::dam_break();
    let mut sim = CpuSimulation::new(&scene).expect("scene");
    let n = sim.positions().len();
    assert_eq!(seed_particles(&scene).len(), n);
    let expected = particle_volume(&scene, n);
    let mesh = mesh_particles(sim.positions(), domain(&scene), &params(&scene));
    assert_closed_outward(&mesh, 2, 0.95);
    let v0 = mesh.volume();
    let rel0 = (v0 - expected).abs() / expected;
    eprintln!("frame 0: mesh {v0:.6e} m³, particles {expected:.6e} m³ ({rel0:+.4})");
    assert!(rel0 < 0.05, "frame 0 mesh volume off by {rel0:.4}");
    // Bounds: the column from the walls to its free faces (within a sample spacing).
    let (lo, hi) = mesh.bounds().expect("mesh");
    let h = params(&scene).spacing;
    assert!(lo.abs().max_element() < 1e-6, "cap off the walls: {lo}");
    assert!(
        (hi - Vec3::new(0.25, 0.3, 0.2)).abs().max_element() < h,
        "{hi}"
    );

    for frame in 1..=6 {
        sim.advance_frame().expect("frame");
        if frame % 3 != 0 {
            continue;
        }
        let mesh = mesh_particles(sim.positions(), domain(&scene), &params(&scene));
        let topo = mesh.topology();
        assert!(topo.is_closed_manifold(), "frame {frame}: {topo:?}");
        let rel = (mesh.volume() - expected).abs() / expected;
        eprintln!("frame {frame}: mesh {:.6e} m³ ({rel:+.4})", mesh.volume());
        assert!(rel < 0.10, "frame {frame}: mesh volume off by {rel:.4}");
    }
}

#[test]
fn meshing_does_not_depend_on_the_thread_count() {
    let mut scene = Scene::dam_break();
    scene.fluid[0].max = [0.2, 0.15, 0.1];
    let positions = seed_particles(&scene);
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool")
            .install(|| mesh_particles(&positions, domain(&scene), &params(&scene)))
    };
    let one = run(1);
    assert!(!one.triangles.is_empty());
    assert_eq!(one, run(3));
}
