//! Surface reconstruction against analytic fields and the dam break: closed,
//! manifold, outward-oriented meshes whose enclosed volume matches the liquid.

use std::f64::consts::PI;

use glam::Vec3;
use surge_core::{FreeSurface, Scene};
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

/// The mean particle count of the cells whose 27-cell neighbourhood holds particles everywhere
/// (the liquid's interior, away from its surface), particles per cell.
fn interior_density(scene: &Scene, positions: &[Vec3]) -> f64 {
    let g = scene.grid();
    let mut counts = vec![0u32; g.cell_count()];
    for x in positions {
        counts[surge_cpu::bin::cell_of(&g, *x)] += 1;
    }
    let [nx, ny, nz] = g.dims;
    let at = |i: usize, j: usize, k: usize| counts[i + nx * (j + ny * k)];
    let (mut sum, mut cells) = (0u64, 0u64);
    for k in 1..nz - 1 {
        for j in 1..ny - 1 {
            for i in 1..nx - 1 {
                let full = (0..27).all(|n| at(i + n % 3 - 1, j + n / 3 % 3 - 1, k + n / 9 - 1) > 0);
                if full {
                    sum += u64::from(at(i, j, k));
                    cells += 1;
                }
            }
        }
    }
    sum as f64 / cells.max(1) as f64
}

/// The dam break (1 cm cells, 8 particles a cell) with volume correction `kappa`, meshed at frames
/// 0, 3 and 6: per frame the mesh volume, the particles' nominal volume N Δx³ / ppc and the
/// volume they fill at the density of the liquid's interior, N Δx³ / [`interior_density`] (m³).
fn dam_break_volumes(kappa: f64) -> Vec<(f64, f64, f64)> {
    let mut scene = Scene::dam_break();
    scene.physics.volume_correction = kappa;
    let mut sim = CpuSimulation::new(&scene).expect("scene");
    let n = sim.positions().len();
    assert_eq!(seed_particles(&scene).len(), n);
    let nominal = particle_volume(&scene, n);
    let mut out = Vec::new();
    for frame in 0..=6 {
        if frame > 0 {
            sim.advance_frame().expect("frame");
        }
        if frame % 3 != 0 {
            continue;
        }
        let mesh = mesh_particles(sim.positions(), domain(&scene), &params(&scene));
        let topo = mesh.topology();
        assert!(topo.is_closed_manifold(), "frame {frame}: {topo:?}");
        if frame == 0 {
            assert_closed_outward(&mesh, 2, 0.95);
            // Bounds: the column from the walls to its free faces (within a sample spacing).
            let (lo, hi) = mesh.bounds().expect("mesh");
            let h = params(&scene).spacing;
            assert!(lo.abs().max_element() < 1e-6, "cap off the walls: {lo}");
            assert!(
                (hi - Vec3::new(0.25, 0.3, 0.2)).abs().max_element() < h,
                "{hi}"
            );
        }
        let density = interior_density(&scene, sim.positions());
        let filled = n as f64 * scene.domain.cell_size.powi(3) / density;
        let v = mesh.volume();
        eprintln!(
            "κ {kappa}, frame {frame}: mesh {v:.6e} m³, nominal {nominal:.6e} m³ ({:+.4}), \
             interior {density:.3} particles a cell, filled {filled:.6e} m³ ({:+.4})",
            v / nominal - 1.0,
            v / filled - 1.0
        );
        out.push((v, nominal, filled));
    }
    out
}

/// Without the volume correction the particles keep their density and the mesh of the dam break
/// encloses their nominal volume within 2 % at frames 0, 3 and 6 (measured +0.38 %, +0.33 %,
/// +0.38 %), the front's thin sheet included.
#[test]
fn dam_break_mesh_volume_matches_the_particles() {
    for (frame, (mesh, nominal, _)) in dam_break_volumes(0.0).into_iter().enumerate() {
        let rel = mesh / nominal - 1.0;
        assert!(
            rel.abs() < 0.02,
            "frame {}: mesh volume off by {rel:+.4}",
            3 * frame
        );
    }
}

/// With the default volume correction the mesh of the dam break encloses the particles' nominal
/// volume within 2 % at frames 0, 3 and 6 (measured +0.38 %, +0.35 %, +0.42 %; the interior holds
/// 7.995 particles a cell at frame 6), and the volume they fill at their interior density as
/// well (+0.38 %, +0.35 %, +0.36 %). Under the one-sided correction of before the liquid spread
/// (7.73 particles a cell at frame 6) and the mesh came out 3.9 % over the nominal volume.
#[test]
fn dam_break_mesh_volume_follows_the_liquid_under_volume_correction() {
    let volumes = dam_break_volumes(surge_core::DEFAULT_VOLUME_CORRECTION);
    for (frame, (mesh, nominal, filled)) in volumes.into_iter().enumerate() {
        for (what, reference) in [("nominal", nominal), ("filled", filled)] {
            let rel = mesh / reference - 1.0;
            assert!(
                rel.abs() < 0.02,
                "frame {}: mesh volume off the {what} volume by {rel:+.4}",
                3 * frame
            );
        }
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
/// box, away from every wall, meshes to the volume it holds: the particle radius, the kernel
/// radius and the level-set filter are calibrated together
/// (`surge_core::surface::RADIUS_PER_SPACING`, `KERNEL_PER_RADIUS`, `SMOOTHING_PASSES`). The wide
/// kernel that flattens a still surface rounds the cube's edges and corners, which the larger
/// radius makes up for by moving the faces out. Seeded as scenes are (the surface band on the
/// sub-cell lattice, `surge_core::seed`) it meshes −3.41 %, −0.10 %, +0.46 % at 1, 2 and 3
/// samples per cell, within 4 % at 1 (its coarse samples cut the corners most) and 3 % at the
/// default 2 and at 3; with the surface jittered too (`solver.jitter_surface`, which is what a
/// surface looks like once the liquid has moved) −1.58 %, +1.55 %, +2.09 %, within 3 %. Without
/// the filter and with the radius of before (0.8 spacings, R = 2r) the jittered cube meshed 9 %
/// too large at 2 samples per cell; with r = 0.9 spacings, R = 2r and two filter passes it meshed
/// −0.8 %, +0.4 %, +2.9 %.
#[test]
fn weightless_cube_meshes_to_its_volume() {
    for jitter_surface in [false, true] {
        let mut scene = box_scene([0.2; 3], [0.05; 3], [0.15; 3]);
        scene.solver.jitter_surface = jitter_surface;
        let positions = seed_particles(&scene);
        let expected = particle_volume(&scene, positions.len());
        assert!((expected - 1e-3).abs() < 1e-12, "{expected}");
        for resolution in [1, 2, 3] {
            let mesh = mesh_particles(&positions, domain(&scene), &params_at(&scene, resolution));
            assert_closed_outward(&mesh, 2, 0.95);
            let rel = (mesh.volume() - expected) / expected;
            eprintln!(
                "cube, jitter_surface {jitter_surface}, resolution {resolution}: mesh {:.6e} m³ ({rel:+.4})",
                mesh.volume()
            );
            let bound = if resolution == 1 && !jitter_surface {
                0.04
            } else {
                0.03
            };
            assert!(
                rel.abs() < bound,
                "jitter_surface {jitter_surface}, resolution {resolution}: volume off by {rel:+.4}"
            );
        }
    }
}

/// A still tank (20 × 5 × 20 cells of liquid against the floor and walls): its top meshes flat and
/// at its height. Over the vertices of the top away from the walls, the largest angle between the
/// mesh's normal (∇φ) and the vertical stays below 5°, and their mean height is within 1.5 mm
/// (0.15 cells) of the water line: the radius that keeps the seeded cube's volume, whose edges the
/// wide kernel rounds, puts flat faces a little outside the particles' extent (it was +0.45 mm
/// with the narrow kernel of before). Measured 2.02° and +1.04 mm seeded as scenes are (the top two
/// cells on the sub-cell lattice, `surge_core::seed`; the jittered cells below still reach the
/// kernel), 3.80° and +1.37 mm with the top jittered too (`solver.jitter_surface`): there the raw
/// field with r = 0.9 spacings and R = 2r gave 90°, two filter passes on it 9.9°, and the kernel
/// of R = 4.4 spacings averages the jittered top layer over more particles.
#[test]
fn still_tank_top_is_flat_and_level() {
    for jitter_surface in [false, true] {
        let mut scene = box_scene([0.2, 0.1, 0.2], [0.0; 3], [0.2, 0.05, 0.2]);
        scene.solver.jitter_surface = jitter_surface;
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
            "still tank, jitter_surface {jitter_surface}: {count} top vertices, largest normal deviation {worst:.2}°, mean height {height:.5} m"
        );
        assert!(
            worst < 5.0,
            "jitter_surface {jitter_surface}: top normals up to {worst:.2}° off the vertical"
        );
        assert!(
            (height - 0.05).abs() < 0.0015,
            "jitter_surface {jitter_surface}: top at {height} m, water line 0.05 m"
        );
    }
}

/// The particle-count volume Σ min(1, n/ppc)·Δx³ of `positions` (what the volume correction
/// drives; `surge-cpu/tests/soak.rs`), m³.
fn count_volume(scene: &Scene, positions: &[Vec3]) -> f64 {
    let g = scene.grid();
    let ppc = f64::from(scene.solver.particles_per_cell);
    let mut counts = vec![0u32; g.cell_count()];
    for x in positions {
        counts[surge_cpu::bin::cell_of(&g, *x)] += 1;
    }
    let cell = f64::from(g.dx).powi(3);
    counts
        .iter()
        .map(|&n| (f64::from(n) / ppc).min(1.0) * cell)
        .sum()
}

/// Issue 18 item 3: the liquid's volume measured independently of what the volume correction
/// drives, as the enclosed volume of the surface mesh, over the first second of the 32-cell
/// sloshing tank (the case of `surge-cpu/tests/soak.rs`, particles on the seeded lattice) with
/// volume correction `kappa`, sampled every 0.1 s: the worst relative change of the mesh's volume
/// and of the particle-count volume.
fn sloshing_volumes(kappa: f64) -> (f64, f64) {
    sloshing_volumes_over(FreeSurface::default(), kappa, 1.0, 0.1)
}

/// [`sloshing_volumes`] under `surface` over `seconds`, sampled every `every` seconds.
fn sloshing_volumes_over(surface: FreeSurface, kappa: f64, seconds: f64, every: f64) -> (f64, f64) {
    let mut case = surge_core::reference::Sloshing::new(32, 0.005);
    case.scene.solver.free_surface = surface;
    case.scene.physics.volume_correction = kappa;
    let scene = case.scene.clone();
    let v = vec![Vec3::ZERO; case.positions.len()];
    let mut sim = CpuSimulation::from_particles(&scene, case.positions.clone(), v).expect("valid");
    let mesh0 = mesh_particles(sim.positions(), domain(&scene), &params(&scene)).volume();
    let count0 = count_volume(&scene, sim.positions());
    let (mut worst_mesh, mut worst_count) = (0.0f64, 0.0f64);
    let mut next = every;
    while sim.time() < seconds {
        sim.advance_frame().expect("stable");
        if sim.time() + 1e-9 >= next {
            next += every;
            let mesh = mesh_particles(sim.positions(), domain(&scene), &params(&scene)).volume();
            let count = count_volume(&scene, sim.positions());
            let (dm, dc) = (mesh / mesh0 - 1.0, count / count0 - 1.0);
            worst_mesh = worst_mesh.max(dm.abs());
            worst_count = worst_count.max(dc.abs());
            eprintln!(
                "{} κ {kappa}, t = {:.2} s: mesh {:+.3} %, particle count {:+.3} %",
                surface.name(),
                sim.time(),
                dm * 100.0,
                dc * 100.0
            );
        }
    }
    eprintln!(
        "{} κ {kappa}: worst over {seconds} s: mesh {:.3} %, particle count {:.3} %",
        surface.name(),
        worst_mesh * 100.0,
        worst_count * 100.0
    );
    (worst_mesh, worst_count)
}

/// Without the volume correction the sloshing liquid keeps its volume by the mesh (measured on the
/// default ghost-fluid surface: within 0.07 % over the first second; the cell-centre surface
/// 0.10 %) while the particle-count volume, the quantity the correction drives, reads up to 8.1 %
/// less (7.9 %): FLIP's disorder leaves some cells above the rest
/// count and some below, and `min(1, n/ppc)` counts the surplus of the first as nothing. The
/// count's transient (6.7 % in `soak.rs`) is that misreading, not a loss of liquid. The one-sided
/// correction of before (only over-dense cells spread) answered the misreading by spreading the
/// liquid: its mesh volume grew by 11.7 % in that second at κ = 0.01 (37 % at κ = 0.1); the
/// signed one keeps it (the tests below; docs/NUMERICS.md, "Volume correction").
#[test]
fn sloshing_volume_by_the_mesh_holds_while_the_particle_count_dips() {
    let (mesh, count) = sloshing_volumes(0.0);
    assert!(mesh < 0.005, "mesh volume moved by {:.3} %", mesh * 100.0);
    assert!(
        count > 0.03,
        "particle-count volume moved only {:.3} %",
        count * 100.0
    );
}

/// With the default correction (κ = 0.01) the mesh volume holds over the first second: measured
/// within 0.07 % (the cell-centre surface 0.27 %; the one-sided correction of before: +11.7 %; `cargo test --release --locked -p
/// surge-io --test surface sloshing -- --nocapture`).
#[test]
fn sloshing_volume_by_the_mesh_holds_with_the_default_correction() {
    let (mesh, _) = sloshing_volumes(surge_core::DEFAULT_VOLUME_CORRECTION);
    assert!(mesh < 0.006, "mesh volume moved by {:.3} %", mesh * 100.0);
}

/// With a stiff correction (κ = 0.1) too: measured within 1.26 % over the first second (the
/// cell-centre surface 1.25 %; before: +37 %).
#[test]
fn sloshing_volume_by_the_mesh_holds_with_a_stiff_correction() {
    let (mesh, _) = sloshing_volumes(0.1);
    assert!(mesh < 0.02, "mesh volume moved by {:.3} %", mesh * 100.0);
}

/// Over ten seconds at κ = 0.5, where a correction that also trades cells a particle or two off
/// rest (no dead band, `surge_cpu::volume::DEAD_BAND`) piles the particles on the cell faces and
/// walls and the mesh volume shrinks by 20 % (κ = 0.1: 8.9 %); with the dead band measured
/// within 1.49 % (sampled every second). The dead band is the subject, so the cell-centre surface:
/// under the ghost fluid's the liquid itself loses volume over ten seconds, by the mesh 1.55 %
/// uncorrected and 4.98 % at κ = 0.5 (`sloshing_volume_report_by_surface`).
#[test]
fn sloshing_volume_by_the_mesh_holds_for_ten_seconds_at_kappa_one_half() {
    let (mesh, _) = sloshing_volumes_over(FreeSurface::CellCentre, 0.5, 10.0, 1.0);
    assert!(mesh < 0.02, "mesh volume moved by {:.3} %", mesh * 100.0);
}

/// The default surface (ghost fluid) and correction (κ = 0.01) over ten seconds: the mesh volume
/// holds within 0.6 % (measured 0.48 %, sampled every second; the cell-centre surface 0.32 %),
/// the correction making up the ghost-fluid surface's own loss (1.55 % uncorrected,
/// `sloshing_volume_report_by_surface`).
#[test]
fn sloshing_volume_by_the_mesh_holds_for_ten_seconds_by_default() {
    let (mesh, _) = sloshing_volumes_over(
        FreeSurface::default(),
        surge_core::DEFAULT_VOLUME_CORRECTION,
        10.0,
        1.0,
    );
    assert!(mesh < 0.006, "mesh volume moved by {:.3} %", mesh * 100.0);
}

/// For the record (`-- --ignored --nocapture`, 1 min): the sloshing tank over ten seconds under
/// both surfaces at κ = 0, 0.01 and 0.5, sampled every second. Measured, the worst change of the
/// mesh volume (of the particle count): cell centre 0.09 % (6.49 %), 0.32 % (6.42 %), 1.49 %
/// (5.25 %); ghost fluid 1.55 % (9.31 %), 0.48 % (6.95 %), 4.98 % (5.79 %). The ghost-fluid liquid
/// shrinks steadily without the correction (−0.04 %, −0.24 %, −0.58 % at 1, 2, 3 s; −1.55 % at
/// 10 s), which the cell-centre one does not: a loss of the surface condition itself, not of the
/// correction, though a stiff correction does not make it up (4.98 % against 1.49 % at κ = 0.5).
#[test]
#[ignore = "report, run by hand (1 min)"]
fn sloshing_volume_report_by_surface() {
    for (surface, bounds) in [
        (FreeSurface::CellCentre, [0.005, 0.006, 0.02]),
        (FreeSurface::GhostFluid, [0.02, 0.006, 0.06]),
    ] {
        for (kappa, bound) in [0.0, 0.01, 0.5].into_iter().zip(bounds) {
            let (mesh, count) = sloshing_volumes_over(surface, kappa, 10.0, 1.0);
            eprintln!(
                "== {} κ {kappa}: worst over 10 s: mesh {:.3} %, particle count {:.3} %",
                surface.name(),
                mesh * 100.0,
                count * 100.0
            );
            assert!(mesh < bound, "{} κ {kappa}: {mesh}", surface.name());
        }
    }
}

/// For the record (`-- --ignored --nocapture`, 15 s): the soak of `surge-cpu/tests/soak.rs` (8 × 8
/// × 8 cells of 1 cm, a 3 × 6 × 8-cell column collapsing and sloshing at 400 fps for 10,000
/// substeps) under both surfaces, uncorrected and at the default κ = 0.01, meshed every 2000
/// substeps. Measured at the end, the mesh volume (the particle count): cell centre −2.25 %
/// (−9.29 %) and −2.34 % (−4.34 %), both settled by 2000 substeps; ghost fluid −8.67 % (−18.2 %),
/// still shrinking at the end (−5.33 %, −6.11 %, −7.58 %, −8.01 % at 2000 … 8000), and +0.18 %
/// (−5.99 %): the default correction makes up the ghost-fluid surface's own loss.
#[test]
#[ignore = "report, run by hand (15 s)"]
fn soak_volume_report_by_surface() {
    for (surface, kappa, bound) in [
        (FreeSurface::CellCentre, 0.0, 0.03),
        (FreeSurface::CellCentre, 0.01, 0.03),
        (FreeSurface::GhostFluid, 0.0, 0.1),
        (FreeSurface::GhostFluid, 0.01, 0.01),
    ] {
        let mut scene = surge_core::reference::tank([0.08, 0.08, 0.08], 0.01, [0.03, 0.06, 0.08]);
        scene.time.fps = 400.0;
        scene.solver.free_surface = surface;
        scene.physics.volume_correction = kappa;
        let mut sim = CpuSimulation::new(&scene).expect("valid scene");
        let mesh0 = mesh_particles(sim.positions(), domain(&scene), &params(&scene)).volume();
        let count0 = count_volume(&scene, sim.positions());
        let mut next = 2000;
        let mut mesh = mesh0;
        while sim.substeps() < 10_000 {
            sim.advance_frame().expect("stable");
            if sim.substeps() >= next {
                next += 2000;
                mesh = mesh_particles(sim.positions(), domain(&scene), &params(&scene)).volume();
                let count = count_volume(&scene, sim.positions());
                eprintln!(
                    "soak {} κ {kappa}, {} substeps: mesh {:+.3} %, particle count {:+.3} %",
                    surface.name(),
                    sim.substeps(),
                    (mesh / mesh0 - 1.0) * 100.0,
                    (count / count0 - 1.0) * 100.0
                );
            }
        }
        let drift = mesh / mesh0 - 1.0;
        assert!(drift.abs() < bound, "{} κ {kappa}: {drift}", surface.name());
    }
}
