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
    assert!(rel0 < 0.01, "frame 0 mesh volume off by {rel0:.4}");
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
        // Measured +1.3 % at frame 3 and +3.4 % at frame 6, where the front has spread into a
        // sheet a few particles thick, which meshes thicker than it is.
        let allowed = if frame <= 3 { 0.02 } else { 0.05 };
        assert!(rel < allowed, "frame {frame}: mesh volume off by {rel:.4}");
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

/// A scene of `size` (m) at 1 cm cells with one box of liquid from `min` to `max`.
fn box_scene(size: [f64; 3], min: [f64; 3], max: [f64; 3]) -> Scene {
    let mut scene = Scene::dam_break();
    scene.domain.size = size;
    scene.domain.cell_size = 0.01;
    scene.fluid = vec![surge_core::FluidBox { min, max }];
    scene
}

fn params_at(scene: &Scene, resolution: u32) -> SurfaceParams {
    SurfaceParams::for_grid(
        scene.domain.cell_size as f32,
        scene.solver.particles_per_cell,
        resolution,
    )
}

/// A cube of 10 × 10 × 10 cells of seeded liquid (8 particles a cell) in the middle of a 20-cell
/// box, away from every wall, meshes to the volume it holds within 3 % at 1, 2 and 3 samples per
/// cell: the particle radius and the level-set filter are calibrated together
/// (`surge_core::surface::RADIUS_PER_SPACING`, `SMOOTHING_PASSES`). Without the filter and with
/// the radius of before (0.8 spacings) this cube meshed 9 % too large at 2 samples per cell.
#[test]
fn weightless_cube_meshes_to_its_volume() {
    let scene = box_scene([0.2; 3], [0.05; 3], [0.15; 3]);
    let positions = seed_particles(&scene);
    let expected = particle_volume(&scene, positions.len());
    assert!((expected - 1e-3).abs() < 1e-12, "{expected}");
    for resolution in [1, 2, 3] {
        let mesh = mesh_particles(&positions, domain(&scene), &params_at(&scene, resolution));
        assert_closed_outward(&mesh, 2, 0.95);
        let rel = (mesh.volume() - expected) / expected;
        eprintln!(
            "cube, resolution {resolution}: mesh {:.6e} m³ ({rel:+.4})",
            mesh.volume()
        );
        assert!(
            rel.abs() < 0.03,
            "resolution {resolution}: volume off by {rel:+.4}"
        );
    }
}

/// A still tank (20 × 5 × 20 cells of liquid against the floor and walls, seeded with jitter):
/// its top meshes flat and at its height. Over the vertices of the top away from the walls, the
/// largest angle between the mesh's normal (∇φ) and the vertical stays below 12° (the raw field
/// gave 90°; the faces' own normals 71° raw, 13° filtered), and their mean height is within a
/// tenth of a cell of the water line.
#[test]
fn still_tank_top_is_flat_and_level() {
    let scene = box_scene([0.2, 0.1, 0.2], [0.0; 3], [0.2, 0.05, 0.2]);
    let positions = seed_particles(&scene);
    let mesh = mesh_particles(&positions, domain(&scene), &params_at(&scene, 2));
    let top = |p: Vec3| {
        (p.y - 0.05).abs() < 0.005 && p.x > 0.02 && p.x < 0.18 && p.z > 0.02 && p.z < 0.18
    };
    let (mut worst, mut sum, mut count) = (0.0f64, 0.0f64, 0usize);
    for (p, n) in mesh.positions.iter().zip(&mesh.normals) {
        if top(*p) {
            let cos = f64::from(n.normalize().y).clamp(-1.0, 1.0);
            worst = worst.max(cos.acos().to_degrees());
            sum += f64::from(p.y);
            count += 1;
        }
    }
    assert!(count > 1000, "{count} top vertices");
    let height = sum / count as f64;
    eprintln!(
        "still tank: {count} top vertices, largest normal deviation {worst:.2}°, mean height {height:.5} m"
    );
    assert!(
        worst < 12.0,
        "top normals up to {worst:.2}° off the vertical"
    );
    assert!(
        (height - 0.05).abs() < 0.001,
        "top at {height} m, water line 0.05 m"
    );
}
