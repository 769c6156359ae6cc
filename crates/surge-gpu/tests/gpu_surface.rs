//! The GPU surface reconstruction (`surge_gpu::surface`) against its CPU twin
//! (`surge_io::surface`) on the adapter wgpu finds (lavapipe in CI), on small grids:
//! - φ: the same node grid, max |Δφ| ≤ [`PHI_TOLERANCE`] · h (float rounding: the GPU sums in
//!   the CPU's order, but may fuse multiply-adds and round division and sqrt differently);
//! - marching tetrahedra on the same φ (the GPU's, read back): the CPU's mesh exactly — the same
//!   triangles, vertices in the same order, positions and normals to float rounding;
//! - the whole pipeline: the same vertex and face counts, the same vertices to [`VERTEX_TOLERANCE`]
//!   · h, volumes within 0.1 %, closed manifolds.
//!
//! On a seeded box of particles (its own upload) and on a dam-break frame simulated on the GPU
//! (the simulation's own, reordered particle buffer), and bit-identical when run twice.

use glam::Vec3;
use surge_core::{FluidBox, Scene};
use surge_gpu::GpuSimulation;
use surge_gpu::surface::{GpuSurface, ParticleSource};
use surge_gpu::testing::{test_context, upload};
use surge_io::surface::{LevelSet, Mesh, SurfaceParams, march, particle_level_set};

/// Largest |φ_gpu − φ_cpu| allowed, in sample spacings.
const PHI_TOLERANCE: f32 = 1e-5;
/// Largest distance between a GPU vertex and the CPU's, in sample spacings, when both meshes come
/// from their own φ (a φ difference δ moves a vertex by about δ / |∇φ| ≈ δ).
const VERTEX_TOLERANCE: f32 = 1e-4;

fn domain(scene: &Scene) -> Vec3 {
    let [x, y, z] = scene.domain.size.map(|s| s as f32);
    Vec3::new(x, y, z)
}

fn params(scene: &Scene, resolution: u32) -> SurfaceParams {
    SurfaceParams::for_grid(
        scene.domain.cell_size as f32,
        scene.solver.particles_per_cell,
        resolution,
    )
}

/// A 0.8 × 0.4 × 0.2 m tank at 2 cm cells (40 × 20 × 10) with a column of liquid whose faces are
/// not on cell or bin boundaries.
fn small_dam_break() -> Scene {
    let mut s = Scene::dam_break();
    s.domain.cell_size = 0.02;
    s.fluid = vec![FluidBox {
        min: [0.0, 0.0, 0.0],
        max: [0.27, 0.31, 0.15],
    }];
    s
}

/// A [`GpuSurface`] of `scene`'s domain over the `capacity` particles in `positions` (slot order is
/// the original order: no ids).
fn surface_of(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    scene: &Scene,
    p: &SurfaceParams,
    positions: &wgpu::Buffer,
    capacity: u32,
) -> Result<GpuSurface, surge_gpu::GpuError> {
    let source = ParticleSource {
        positions,
        ids: None,
        capacity,
    };
    GpuSurface::new(device, queue, domain(scene), p, source)
}

fn vec4s(positions: &[Vec3]) -> Vec<[f32; 4]> {
    positions.iter().map(|p| [p.x, p.y, p.z, 1.0]).collect()
}

fn assert_same_grid(gpu: &LevelSet, cpu: &LevelSet) {
    assert_eq!(gpu.dims, cpu.dims);
    assert_eq!(gpu.origin, cpu.origin);
    assert_eq!(gpu.spacing, cpu.spacing);
    assert_eq!(gpu.phi.len(), cpu.phi.len());
}

/// max |Δφ| / h, asserted within [`PHI_TOLERANCE`].
fn assert_phi_close(gpu: &LevelSet, cpu: &LevelSet, what: &str) -> f32 {
    assert_same_grid(gpu, cpu);
    let (worst, at) = gpu
        .phi
        .iter()
        .zip(&cpu.phi)
        .enumerate()
        .map(|(n, (g, c))| ((g - c).abs(), n))
        .fold((0.0f32, 0), |a, b| if b.0 > a.0 { b } else { a });
    let rel = worst / cpu.spacing;
    eprintln!(
        "{what}: {} nodes, max |Δφ| = {worst:.3e} m = {rel:.3e} h (node {at})",
        cpu.phi.len()
    );
    assert!(
        rel <= PHI_TOLERANCE,
        "{what}: node {at}: GPU φ {} vs CPU {} ({rel:.3e} h)",
        gpu.phi[at],
        cpu.phi[at]
    );
    let inside = |ls: &LevelSet| ls.phi.iter().filter(|&&p| p < 0.0).count();
    assert!(inside(cpu) > 0, "{what}: no liquid");
    rel
}

/// The GPU's triangles equal the CPU's; vertices match in order within `tolerance` · h; normals
/// within 1e-3 (where a vertex normal falls back to the edge direction both sides agree).
fn assert_same_mesh(gpu: &Mesh, cpu: &Mesh, h: f32, tolerance: f32, what: &str) {
    assert_eq!(gpu.positions.len(), cpu.positions.len(), "{what}: vertices");
    assert_eq!(gpu.triangles.len(), cpu.triangles.len(), "{what}: faces");
    assert!(!cpu.triangles.is_empty(), "{what}: empty mesh");
    assert_eq!(gpu.triangles, cpu.triangles, "{what}: triangles");
    let worst = gpu
        .positions
        .iter()
        .zip(&cpu.positions)
        .map(|(g, c)| (*g - *c).abs().max_element())
        .fold(0.0f32, f32::max);
    let worst_normal = gpu
        .normals
        .iter()
        .zip(&cpu.normals)
        .map(|(g, c)| (*g - *c).abs().max_element())
        .fold(0.0f32, f32::max);
    eprintln!(
        "{what}: {} vertices, {} faces; max vertex offset {:.3e} h, max normal difference {worst_normal:.3e}",
        cpu.positions.len(),
        cpu.triangles.len(),
        worst / h
    );
    assert!(worst <= tolerance * h, "{what}: vertex off by {worst} m");
    assert!(worst_normal <= 1e-3, "{what}: normal off by {worst_normal}");
    let topo = gpu.topology();
    assert!(topo.is_closed_manifold(), "{what}: {topo:?}");
    let (vg, vc) = (gpu.volume(), cpu.volume());
    let rel = (vg - vc).abs() / vc;
    eprintln!("{what}: volume GPU {vg:.6e} m³, CPU {vc:.6e} m³ ({rel:.2e})");
    assert!(vc > 0.0 && rel < 1e-3, "{what}: volume {vg} vs {vc}");
}

#[test]
fn seeded_box_level_set_and_mesh_match_the_cpu() {
    let Some(ctx) = test_context() else { return };
    let (device, queue) = (&ctx.device, &ctx.queue);
    let scene = small_dam_break();
    let positions = surge_cpu::seed::seed_particles(&scene);
    let n = positions.len() as u32;
    assert_ne!(n % 256, 0, "an awkward particle count");
    let buffer = upload(device, queue, "positions", &vec4s(&positions));
    for resolution in [1, 2] {
        let p = params(&scene, resolution);
        let mut gpu = surface_of(device, queue, &scene, &p, &buffer, n).expect("surface");
        let what = format!("box, resolution {resolution}");
        let cpu_ls = particle_level_set(&positions, domain(&scene), &p);
        let gpu_ls = gpu.level_set(device, queue, n).expect("level set");
        assert_phi_close(&gpu_ls, &cpu_ls, &what);

        // Marching alone: the GPU mesh of its own φ is the CPU's march of that φ.
        let gpu_mesh = gpu.mesh(device, queue, n).expect("mesh");
        let same_phi = march(&gpu_ls);
        assert_same_mesh(
            &gpu_mesh,
            &same_phi,
            p.spacing,
            1e-5,
            &format!("{what}, same φ"),
        );
        // The whole pipeline against the CPU's.
        let cpu_mesh = march(&cpu_ls);
        assert_same_mesh(&gpu_mesh, &cpu_mesh, p.spacing, VERTEX_TOLERANCE, &what);
        // The box meshes to the liquid's own volume (as the CPU's test of the same parameters).
        let liquid = f64::from(n) * scene.domain.cell_size.powi(3)
            / f64::from(scene.solver.particles_per_cell);
        let rel = (gpu_mesh.volume() - liquid).abs() / liquid;
        assert!(rel < 0.05, "{what}: volume off the particles' by {rel:.4}");

        // Twice: bit-identical.
        let again = gpu.mesh(device, queue, n).expect("mesh");
        assert_eq!(again, gpu_mesh, "{what}: not deterministic");

        // Fewer live particles than slots: only the first `m` count.
        let m = n / 3;
        let part = gpu.level_set(device, queue, m).expect("level set");
        let cpu_part = particle_level_set(&positions[..m as usize], domain(&scene), &p);
        assert_phi_close(&part, &cpu_part, &format!("{what}, first {m} particles"));
    }
}

#[test]
fn empty_and_outside_particles() {
    let Some(ctx) = test_context() else { return };
    let (device, queue) = (&ctx.device, &ctx.queue);
    let scene = small_dam_break();
    let p = params(&scene, 1);
    // Particles beyond the walls land in the boundary bins, as on the CPU.
    let positions: Vec<Vec3> = (0..301)
        .map(|i| {
            let t = i as f32 / 300.0;
            Vec3::new(-0.1 + 1.0 * t, 0.5 - 0.6 * t, 0.1 + 0.05 * (7.0 * t).sin())
        })
        .collect();
    let buffer = upload(device, queue, "positions", &vec4s(&positions));
    let mut gpu =
        surface_of(device, queue, &scene, &p, &buffer, positions.len() as u32).expect("surface");
    let empty = gpu.mesh(device, queue, 0).expect("mesh");
    assert_eq!(empty, Mesh::default());
    let ls = gpu.level_set(device, queue, 0).expect("level set");
    assert!(ls.phi.iter().all(|&f| f > 0.0), "no particles: all outside");
    let n = positions.len() as u32;
    let gpu_ls = gpu.level_set(device, queue, n).expect("level set");
    let cpu_ls = particle_level_set(&positions, domain(&scene), &p);
    assert_phi_close(&gpu_ls, &cpu_ls, "a line of particles through the walls");
    let mesh = gpu.mesh(device, queue, n).expect("mesh");
    assert_same_mesh(&mesh, &march(&cpu_ls), p.spacing, VERTEX_TOLERANCE, "line");
    assert!(
        gpu.mesh(device, queue, n + 1).is_err(),
        "more particles than slots"
    );
}

#[test]
fn dam_break_frame_from_the_simulation_buffers_matches_the_cpu() {
    let Some(ctx) = test_context() else { return };
    let (device, queue) = (&ctx.device, &ctx.queue);
    let scene = small_dam_break();
    let mut sim = GpuSimulation::new(device, queue, &scene).expect("simulation");
    for _ in 0..3 {
        sim.frame(device, queue, None).expect("frame");
    }
    let p = params(&scene, 2);
    let mut gpu = GpuSurface::for_simulation(device, queue, &sim, &p).expect("surface");
    // The live buffers are in cell order; the bins follow the original order (ids), so the GPU
    // sums as the CPU does over the particles read back in their original order.
    let (positions, _) = sim.read_particles(device, queue).expect("particles");
    let (slots, _) = sim.read_slots(device, queue).expect("slots");
    assert_ne!(positions, slots, "the particles were reordered");
    let n = sim.particle_count();
    let cpu_ls = particle_level_set(&positions, domain(&scene), &p);
    let gpu_ls = gpu.level_set(device, queue, n).expect("level set");
    assert_phi_close(&gpu_ls, &cpu_ls, "dam break frame 3");
    let gpu_mesh = gpu.mesh(device, queue, n).expect("mesh");
    assert_same_mesh(
        &gpu_mesh,
        &march(&gpu_ls),
        p.spacing,
        1e-5,
        "dam break, same φ",
    );
    assert_same_mesh(
        &gpu_mesh,
        &march(&cpu_ls),
        p.spacing,
        VERTEX_TOLERANCE,
        "dam break frame 3",
    );
}

/// Where the device's binding limit splits the particles into chunks, or the sample grid's node
/// buffers exceed it, the reconstruction refuses with a `Limit` error naming the limit (the CLI
/// then meshes on the CPU) instead of binding part of the data.
#[test]
fn refuses_chunked_particles_and_oversized_grids() {
    let Some(ctx) = surge_gpu::testing::test_context_with_buffer_limits(64 << 10, 384 << 10) else {
        return;
    };
    let (device, queue) = (&ctx.device, &ctx.queue);
    // 32 × 16 × 8 cells of 2 cm with 13 440 particles: 4 chunks of at most 4096.
    let mut scene = Scene::dam_break();
    scene.domain.size = [0.64, 0.32, 0.16];
    scene.domain.cell_size = 0.02;
    scene.fluid = vec![FluidBox {
        min: [0.0; 3],
        max: [0.3, 0.28, 0.16],
    }];
    let sim = GpuSimulation::new(device, queue, &scene).expect("simulation");
    assert!(sim.particles().len() > 1, "several chunks");
    let p = params(&scene, 1);
    let e = GpuSurface::for_simulation(device, queue, &sim, &p).expect_err("chunked");
    assert!(
        matches!(e, surge_gpu::GpuError::Limit { .. }) && e.to_string().contains("chunk"),
        "{e}"
    );
    // 4 samples a cell: 130 × 66 × 34 nodes, 1.2 MB of φ, beyond the 64 KiB binding.
    let buffer = upload(device, queue, "positions", &[[0.1f32, 0.1, 0.1, 1.0]]);
    let e = surface_of(device, queue, &scene, &params(&scene, 4), &buffer, 1)
        .expect_err("grid too large");
    assert!(
        e.to_string().contains("max_storage_buffer_binding_size"),
        "{e}"
    );
}

/// The weightless cube of the CPU's `surface` test (10 × 10 × 10 cells of 1 cm, 8 particles a
/// cell, in the middle of a 20-cell box): the GPU reconstruction, filter included, gives the CPU's
/// φ and mesh at 1 and 2 samples per cell (the filter's weight is 1/8 at 1, 1/4 at 2), and the mesh
/// holds the cube's volume within 4 % at 1 sample per cell and 3 % at 2 (the CPU measures −3.41 %
/// and −0.10 % on this seeding, the surface band on the sub-cell lattice).
#[test]
fn weightless_cube_matches_the_cpu_and_its_volume() {
    let Some(ctx) = test_context() else { return };
    let (device, queue) = (&ctx.device, &ctx.queue);
    let mut scene = Scene::dam_break();
    scene.domain.size = [0.2; 3];
    scene.domain.cell_size = 0.01;
    scene.fluid = vec![FluidBox {
        min: [0.05; 3],
        max: [0.15; 3],
    }];
    let positions = surge_cpu::seed::seed_particles(&scene);
    let n = positions.len() as u32;
    let buffer = upload(device, queue, "positions", &vec4s(&positions));
    for resolution in [1, 2] {
        let p = params(&scene, resolution);
        assert!(p.smoothing > 0, "the default reconstruction filters φ");
        let what = format!("cube, resolution {resolution}");
        let mut gpu = surface_of(device, queue, &scene, &p, &buffer, n).expect("surface");
        let cpu_ls = particle_level_set(&positions, domain(&scene), &p);
        let gpu_ls = gpu.level_set(device, queue, n).expect("level set");
        assert_phi_close(&gpu_ls, &cpu_ls, &what);
        let gpu_mesh = gpu.mesh(device, queue, n).expect("mesh");
        assert_same_mesh(
            &gpu_mesh,
            &march(&cpu_ls),
            p.spacing,
            VERTEX_TOLERANCE,
            &what,
        );
        let rel = (gpu_mesh.volume() - 1e-3) / 1e-3;
        eprintln!("{what}: GPU mesh {:.6e} m³ ({rel:+.4})", gpu_mesh.volume());
        let bound = if resolution == 1 { 0.04 } else { 0.03 };
        assert!(rel.abs() < bound, "{what}: volume off by {rel:+.4}");
    }
}
