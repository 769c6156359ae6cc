//! Device memory a GPU run needs, estimated before anything is allocated: the
//! sum of the buffers [`crate::GpuSimulation`] creates, from the same size computations it uses
//! ([`Sizes`] for the particle, field and scratch sets and the multigrid levels; the frame block;
//! the obstacles', viscosity solver's and emitters' buffers), plus the CLI's frame ring of
//! staging buffers. `tests/gpu_memory.rs` checks it against the bytes the crate's buffer
//! creation really counts (`alloc::created_bytes`, with the `testing` feature).

use surge_core::memory::MemoryEstimate;
use surge_core::{Obstacle, Scene};

use crate::MAX_SUBSTEPS_PER_FRAME;
use crate::buffers::Sizes;
use crate::passes::emit;

/// The device memory of a GPU run of `scene` with room for `particles` particles (the capacity:
/// [`Scene::max_particles`] before seeding), chunked for `limits`, and `ring_slots` staging slots
/// of frame output (0 with `--no-frames`), part by part.
pub fn device_estimate(
    scene: &Scene,
    particles: u64,
    limits: &wgpu::Limits,
    ring_slots: usize,
) -> MemoryEstimate {
    let grid = scene.grid();
    let apic = scene.solver.transfer == surge_core::Transfer::Apic;
    let sizes = Sizes::new(&grid, particles)
        .with_affine(apic)
        .with_limits(limits);
    let (cells, faces, n) = (sizes.cells, sizes.faces, sizes.particles);
    let [nx, ny, nz] = sizes.dims.map(u64::from);
    let nodes = (nx + 1) * (ny + 1) * (nz + 1);
    let mut e = MemoryEstimate::default();
    let add = |e: &mut MemoryEstimate, what, bytes: u64| e.push(what, bytes as f64);
    add(
        &mut e,
        "particles, grid, solver and multigrid levels",
        sizes.total_bytes(),
    );
    let viscous = scene.physics.viscosity > 0.0;
    let block = crate::sim::frame_block_bytes(viscous);
    // The frame block and its staging copy; the parameter block; without obstacles the pressure
    // solve's all-open face weights.
    let open_all = if scene.obstacles.is_empty() {
        faces * 4
    } else {
        0
    };
    // The projections' face θ (all 1 with the cell-centre surface, shared by the obstacles' grid
    // passes); with the ghost-fluid surface its level set and sums per cell and its face weights
    // and θ, whose input (all-open without obstacles, counted above; the obstacles' open
    // fractions with them) stands in for the pressure solve's and the θ for the projections'.
    let ghost = scene.solver.free_surface == surge_core::FreeSurface::GhostFluid;
    let theta = if ghost { cells * 20 + faces * 4 } else { 0 } + faces * 4;
    // Surface tension: the indicator and two jump buffers per cell, p_Γ per face (its all-zero
    // stand-in for the projection without surface tension is as large).
    let theta = theta
        + faces * 4
        + if scene.physics.surface_tension > 0.0 {
            cells * 12
        } else {
            0
        };
    add(
        &mut e,
        "frame block and uniforms",
        2 * block + 256 + open_all + theta + crate::passes::pressure::gate_bytes(sizes.dims),
    );
    if !scene.obstacles.is_empty() {
        // Node φ, face open fractions and solid velocities, the saved positions, the classify's
        // cell types, the mesh obstacles' φ lattices (at most one value per node each), and the
        // moving obstacles' per-substep records.
        let meshes = scene
            .obstacles
            .iter()
            .filter(|o| matches!(o.shape, surge_core::ObstacleShape::Mesh(_)))
            .count() as u64;
        let count = scene.obstacles.len() as u64;
        let record = std::mem::size_of::<surge_core::gpu_obstacle::GpuObstacle>() as u64;
        let info = std::mem::size_of::<surge_core::gpu_obstacle::GpuSolidInfo>() as u64;
        let moving = if scene.obstacles.iter().any(Obstacle::moves) {
            (count * record + info) * u64::from(MAX_SUBSTEPS_PER_FRAME)
        } else {
            0
        };
        add(
            &mut e,
            "obstacle fields",
            nodes * 4
                + faces * 8
                + n * 16
                + cells * 4
                + meshes * nodes * 4
                + count * record
                + info
                + moving,
        );
    }
    if viscous {
        // Five per-face vectors (rhs, diagonal, residual, direction, product) and the partials.
        let wg = u64::from(surge_core::gpu::WORKGROUP_SIZE);
        let (mut words, mut level) = (0, faces.div_ceil(wg));
        for _ in 0..=2 {
            words += level;
            level = level.div_ceil(wg);
        }
        add(&mut e, "viscosity solver", faces * 4 * 5 + words * 8 + 64);
    }
    if !scene.emitter.is_empty() || !scene.sink.is_empty() {
        // The per-particle scan (offsets, block sums), the substep rows and the batches.
        let step = std::mem::size_of::<emit::StepRow>() as u64;
        add(
            &mut e,
            "emitters",
            n * 4
                + (n.div_ceil(u64::from(surge_core::gpu::WORKGROUP_SIZE)) + 1) * 4
                + (u64::from(MAX_SUBSTEPS_PER_FRAME) + 1) * step
                + emit::batch_room(scene) * 32
                + 64 * (scene.emitter.len() + scene.sink.len()) as u64,
        );
    }
    if scene.physics.volume_correction > 0.0 {
        // The saved pressure (f32 a cell), the saved solver report and the pass's uniform.
        add(&mut e, "volume correction", cells * 4 + 16 + 16);
    }
    // Each staging slot holds positions and velocities (16 bytes each a particle).
    add(&mut e, "frame ring", ring_slots as u64 * n * 32);
    e
}

/// The largest single buffer of [`device_estimate`], bytes (what `max_buffer_size` and
/// `max_storage_buffer_binding_size` must allow; [`Sizes::check`] names the buffer).
pub fn largest_buffer(scene: &Scene, particles: u64, limits: &wgpu::Limits) -> u64 {
    let apic = scene.solver.transfer == surge_core::Transfer::Apic;
    Sizes::new(&scene.grid(), particles)
        .with_affine(apic)
        .with_limits(limits)
        .largest_buffer()
}
