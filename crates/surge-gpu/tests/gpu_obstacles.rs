//! Obstacles on the GPU: the solid pass (node φ, open fractions, solid velocities) and
//! the particle constraint against their CPU twins (`surge_cpu::solid::SolidField`) on an
//! awkward grid (13×7×5) with a rotated box, a sphere, a cylinder and a moving wall; and the
//! constraint's leak test: fast particles never end inside a one-cell wall or beyond it.

use glam::Vec3;
use surge_core::CellType;
use surge_core::gpu_obstacle::{gpu_mesh_values, gpu_obstacles};
use surge_core::{Axis, FluidBox, Keyframe, Obstacle, ObstacleShape, Scene};
use surge_cpu::solid::{MIN_OPEN, SolidField};
use surge_gpu::GpuContext;
use surge_gpu::buffers::FieldBuffers;
use surge_gpu::buffers::{ParticleBuffers, STATUS_WORDS, ScratchBuffers, Sizes};
use surge_gpu::passes::divergence::DivergencePass;
use surge_gpu::passes::solid::{
    STATUS_MOST_IN_SOLID, STATUS_PARTICLES_IN_SOLID, SolidBuffers, SolidGridPass, SolidPass,
};
use surge_gpu::testing::{params_uniform, read, test_context};
use surge_gpu::timestamps::TimedEncoder;

/// Substep of every test, s, starting at `T0`.
const DT: f64 = 0.01;
const T0: f64 = 0.25;

fn obstacle(shape: ObstacleShape, center: [f64; 3], rotation: [f64; 3]) -> Obstacle {
    Obstacle {
        shape,
        center,
        rotation,
        keyframes: vec![],
    }
}

/// A turned cube as a mesh obstacle (`tests/data/cube.obj`, edge `scale` metres).
fn mesh_cube(center: [f64; 3], scale: f64) -> Obstacle {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/cube.obj");
    let text = std::fs::read_to_string(&path).expect("tests/data/cube.obj");
    let triangles = surge_core::obj::parse_obj(&text).expect("an OBJ");
    obstacle(
        ObstacleShape::Mesh(surge_core::MeshShape {
            file: path,
            scale,
            triangles: std::sync::Arc::new(triangles),
        }),
        center,
        [10.0, 20.0, 30.0],
    )
}

/// 13×7×5 cells of 0.1 m with a rotated box, a sphere, a cylinder along z, a turned mesh cube,
/// and a one-cell wall that moves (and turns) through `[T0, T0 + DT]`.
fn scene() -> Scene {
    let mut s = Scene::dam_break();
    s.domain.size = [1.3, 0.7, 0.5];
    s.domain.cell_size = 0.1;
    s.fluid = vec![FluidBox {
        min: [0.0; 3],
        max: [0.3, 0.4, 0.5],
    }];
    let mut wall = obstacle(
        ObstacleShape::Box {
            size: [0.1, 0.5, 0.6],
        },
        [0.0; 3],
        [0.0; 3],
    );
    wall.keyframes = vec![
        Keyframe {
            time: 0.0,
            position: [0.45, 0.35, 0.25],
            rotation: [0.0; 3],
        },
        Keyframe {
            time: 1.0,
            position: [0.85, 0.3, 0.25],
            rotation: [0.0, 0.0, 40.0],
        },
    ];
    s.obstacles = vec![
        obstacle(
            ObstacleShape::Box {
                size: [0.23, 0.17, 0.31],
            },
            [1.03, 0.22, 0.27],
            [20.0, 35.0, -10.0],
        ),
        obstacle(
            ObstacleShape::Sphere { radius: 0.17 },
            [0.62, 0.51, 0.23],
            [0.0; 3],
        ),
        obstacle(
            ObstacleShape::Cylinder {
                radius: 0.12,
                height: 0.33,
                axis: Axis::Z,
            },
            [1.12, 0.55, 0.2],
            [0.0, 0.0, 15.0],
        ),
        mesh_cube([0.2, 0.52, 0.25], 0.18),
        wall,
    ];
    s
}

struct Gpu {
    ctx: GpuContext,
    pass: SolidPass,
    solid: SolidBuffers,
    particles: ParticleBuffers,
    scratch: ScratchBuffers,
    groups: Vec<surge_gpu::kernel::ChunkBindGroup>,
}

/// The solid pass set up for `scene` with room for `particles` particles and the records of the
/// substep `[T0, T0 + DT]` written.
fn gpu(scene: &Scene, particles: u32) -> Option<Gpu> {
    let ctx = test_context()?;
    let grid = scene.grid();
    let sizes = Sizes::new(&grid, u64::from(particles.max(1)));
    let particle_buffers = ParticleBuffers::new(&ctx.device, &sizes);
    let scratch = ScratchBuffers::new(&ctx.device, &sizes);
    let set = surge_core::ObstacleSet::new(&scene.obstacles, scene.domain.cell_size);
    let records = gpu_obstacles(&set, T0, T0 + DT).expect("analytic shapes have records");
    let solid = SolidBuffers::new(
        &ctx.device,
        &grid,
        records.len() as u32,
        &particle_buffers,
        &gpu_mesh_values(&set),
    );
    solid.write(&ctx.queue, &records);
    let params = params_uniform(
        &ctx.device,
        &ctx.queue,
        &surge_gpu::gpu_params(scene, &grid, particles, DT as f32),
    );
    let pass = SolidPass::new(&ctx.device);
    let groups = pass.bind(
        &ctx.device,
        &params,
        &solid,
        &particle_buffers,
        &scratch.status,
    );
    Some(Gpu {
        ctx,
        pass,
        solid,
        particles: particle_buffers,
        scratch,
        groups,
    })
}

fn concat(v: &[Vec<f32>; 3]) -> Vec<f32> {
    v.concat()
}

/// Node φ within 1e-6 m, open fractions within 1e-5 (a fraction may fall on either side of the
/// MIN_OPEN cut by rounding: then one is 0 and the other below MIN_OPEN + 1e-5), solid
/// velocities within 1e-5 of their largest. Some faces of every kind must be cut, closed and
/// moving, or the test would prove nothing.
#[test]
fn solid_pass_matches_cpu_twin() {
    let scene = scene();
    let Some(g) = gpu(&scene, 1) else { return };
    let grid = scene.grid();
    let mut cpu = SolidField::new(&scene, &grid).expect("obstacles");
    cpu.update(&grid, T0, T0 + DT);

    let mut encoder = g.ctx.device.create_command_encoder(&Default::default());
    g.pass.record_grid(&mut encoder, &g.groups, &grid);
    g.ctx.queue.submit([encoder.finish()]);
    let nodes = cpu.node_phi.len();
    let faces: usize = (0..3).map(|a| grid.face_count(a)).sum();
    let phi: Vec<f32> =
        read(&g.ctx.device, &g.ctx.queue, &g.solid.node_phi, nodes).expect("readback");
    let open: Vec<f32> = read(&g.ctx.device, &g.ctx.queue, &g.solid.open, faces).expect("readback");
    let us: Vec<f32> =
        read(&g.ctx.device, &g.ctx.queue, &g.solid.solid_velocity, faces).expect("readback");

    // The mesh (obstacle 3) holds nodes: its sampled field is compared, not only the analytic ones.
    let set = surge_core::ObstacleSet::new(&scene.obstacles, scene.domain.cell_size);
    let st = set.state(T0, T0 + DT);
    let [nx, ny, _] = grid.dims;
    let in_mesh = (0..nodes)
        .filter(|&n| {
            let (i, j, k) = (
                n % (nx + 1),
                (n / (nx + 1)) % (ny + 1),
                n / ((nx + 1) * (ny + 1)),
            );
            let x = glam::Vec3::new(i as f32, j as f32, k as f32) * grid.dx;
            st.phi_of(3, x) < 0.0
        })
        .count();
    assert!(in_mesh > 0, "no node inside the mesh");
    let phi_err = phi
        .iter()
        .zip(&cpu.node_phi)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(phi_err <= 1e-6, "node φ differs by {phi_err} m");

    let cpu_open = concat(&cpu.open);
    let mut cut = 0;
    for (f, (&a, &b)) in open.iter().zip(&cpu_open).enumerate() {
        let close = (a - b).abs() <= 1e-5 || (a.min(b) == 0.0 && a.max(b) < MIN_OPEN + 1e-5);
        assert!(
            close,
            "face {f}: open fraction {a} on the GPU, {b} on the CPU"
        );
        cut += usize::from(b > 0.0 && b < 1.0);
    }
    let closed = cpu_open.iter().filter(|&&w| w == 0.0).count();
    let walls = 2 * (13 * 7 + 13 * 5 + 7 * 5);
    assert!(cut > 20, "only {cut} cut faces");
    assert!(
        closed > walls + 10,
        "only {} interior faces closed",
        closed - walls
    );

    let cpu_us = concat(&cpu.solid_velocity);
    let scale = cpu_us.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    assert!(
        scale > 0.1,
        "no moving face (largest solid velocity {scale} m/s)"
    );
    let us_err = us
        .iter()
        .zip(&cpu_us)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(
        us_err <= 1e-5 * scale,
        "solid velocities differ by {us_err} m/s (largest {scale})"
    );
}

/// Particles before (outside every solid) and after a random move of up to ±`reach` cells.
fn particles(scene: &Scene, n: usize, reach: f32) -> (Vec<Vec3>, Vec<Vec3>) {
    let set = surge_core::ObstacleSet::new(&scene.obstacles, scene.domain.cell_size);
    let st = set.state(T0, T0);
    let ext = Vec3::from(scene.grid().extent());
    let dx = scene.domain.cell_size as f32;
    let r = |i: u64, s: u32, a: u32| surge_cpu::seed::jitter(7, i, s, a);
    let (mut before, mut after) = (Vec::new(), Vec::new());
    let mut i = 0u64;
    while before.len() < n {
        i += 1;
        let x = Vec3::new(r(i, 0, 0), r(i, 0, 1), r(i, 0, 2)) * ext;
        if st.phi(x) < 0.02 * dx {
            continue;
        }
        let d = Vec3::new(r(i, 1, 0), r(i, 1, 1), r(i, 1, 2)) * 2.0 - Vec3::ONE;
        before.push(x);
        after.push(x + d * reach * dx);
    }
    (before, after)
}

fn to4(v: &[Vec3]) -> Vec<[f32; 4]> {
    v.iter().map(|x| [x.x, x.y, x.z, 1.0]).collect()
}

/// Runs the GPU constraint on `before → after`; returns the positions and the in-solid count.
fn gpu_constrain(g: &Gpu, before: &[Vec3], after: &[Vec3]) -> (Vec<Vec3>, u32) {
    let q = &g.ctx.queue;
    let chunk = &g.particles.chunks[0];
    q.write_buffer(&chunk.positions, 0, bytemuck::cast_slice(&to4(before)));
    q.write_buffer(
        &g.scratch.status,
        0,
        bytemuck::cast_slice(&[0u32; STATUS_WORDS as usize]),
    );
    let mut encoder = g.ctx.device.create_command_encoder(&Default::default());
    g.pass.record_save(&mut encoder, &g.solid, &g.particles);
    q.submit([encoder.finish()]);
    q.write_buffer(&chunk.positions, 0, bytemuck::cast_slice(&to4(after)));
    let mut encoder = g.ctx.device.create_command_encoder(&Default::default());
    g.pass.record_constrain(&mut encoder, &g.groups);
    q.submit([encoder.finish()]);
    let x: Vec<[f32; 4]> =
        read(&g.ctx.device, q, &chunk.positions, before.len()).expect("readback");
    let status: Vec<u32> =
        read(&g.ctx.device, q, &g.scratch.status, STATUS_WORDS as usize).expect("readback");
    (
        x.iter().map(|w| Vec3::new(w[0], w[1], w[2])).collect(),
        status[STATUS_PARTICLES_IN_SOLID as usize],
    )
}

/// 3000 particles moving up to 2.5 cells against four obstacles, one of them moving: positions
/// within 1e-5 m of the CPU twin's for all but a handful (a path sample or bisection step whose
/// φ lies within rounding of the margin may decide the other way: then the two stop points are
/// both on the free side, within a path step), none inside a solid on either backend.
#[test]
fn particle_constraint_matches_cpu_twin() {
    let scene = scene();
    let n = 3000;
    let Some(g) = gpu(&scene, n as u32) else {
        return;
    };
    let grid = scene.grid();
    let (before, after) = particles(&scene, n, 2.5);
    let mut cpu = SolidField::new(&scene, &grid).expect("obstacles");
    cpu.update(&grid, T0, T0 + DT);
    cpu.previous = before.clone();
    let mut cpu_x = after.clone();
    let cpu_count = cpu.constrain_particles(&grid, T0, T0 + DT, &mut cpu_x);
    let (gpu_x, gpu_count) = gpu_constrain(&g, &before, &after);
    assert_eq!(cpu_count, 0, "the CPU twin left particles in a solid");
    assert_eq!(gpu_count, 0, "the GPU left particles in a solid");
    let moved = cpu_x
        .iter()
        .zip(&after)
        .filter(|(a, b)| (**a - **b).length() > 1e-4)
        .count();
    assert!(moved > 100, "only {moved} particles were constrained");
    let off: Vec<usize> = (0..n)
        .filter(|&p| (gpu_x[p] - cpu_x[p]).length() > 1e-5)
        .collect();
    assert!(
        off.len() <= n / 200,
        "{} particles differ from the CPU twin by > 1e-5 m, e.g. {:?}",
        off.len(),
        off.iter()
            .take(3)
            .map(|&p| (gpu_x[p], cpu_x[p]))
            .collect::<Vec<_>>()
    );
    // Independent containment check of the GPU's result with the exact distance at the end.
    let set = surge_core::ObstacleSet::new(&scene.obstacles, scene.domain.cell_size);
    let st = set.state(T0, T0 + DT);
    let inside = gpu_x.iter().filter(|&&x| st.phi(x) < 0.0).count();
    assert_eq!(
        inside, 0,
        "{inside} particles inside a solid after the GPU constraint"
    );
}

/// The leak test of the constraint: particles thrown 6 cells across a static wall one cell thick
/// (aligned with the grid) in one substep all stop on their side of it, none inside.
#[test]
fn fast_particles_never_cross_a_one_cell_wall_on_the_gpu() {
    let mut scene = scene();
    let dx = 0.1f32;
    let wall_lo = 0.6f32;
    scene.obstacles = vec![obstacle(
        ObstacleShape::Box {
            size: [0.1, 0.7, 0.5],
        },
        [f64::from(wall_lo) + 0.05, 0.35, 0.25],
        [0.0; 3],
    )];
    let n = 2000;
    let Some(g) = gpu(&scene, n as u32) else {
        return;
    };
    let r = |i: u64, a: u32| surge_cpu::seed::jitter(11, i, 0, a);
    let before: Vec<Vec3> = (0..n as u64)
        .map(|i| {
            Vec3::new(
                0.1 + r(i, 0) * 0.45,
                0.01 + r(i, 1) * 0.68,
                0.01 + r(i, 2) * 0.48,
            )
        })
        .collect();
    let after: Vec<Vec3> = before.iter().map(|x| *x + Vec3::X * 6.0 * dx).collect();
    let (x, count) = gpu_constrain(&g, &before, &after);
    assert_eq!(count, 0, "the GPU counted particles in the wall");
    let crossed = x.iter().filter(|p| p.x >= wall_lo).count();
    assert_eq!(
        crossed, 0,
        "{crossed} of {n} particles entered or crossed the wall"
    );
    // They were stopped at the wall, not left behind: within a cell of it.
    let far = x.iter().filter(|p| p.x < wall_lo - dx).count();
    assert_eq!(far, 0, "{far} particles stopped short of the wall");
}

fn split(grid: &surge_core::Grid, v: &[f32]) -> [Vec<f32>; 3] {
    let nu = grid.face_count(0);
    let nv = grid.face_count(1);
    [
        v[..nu].to_vec(),
        v[nu..nu + nv].to_vec(),
        v[nu + nv..].to_vec(),
    ]
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

fn max_abs(a: &[f32]) -> f32 {
    a.iter().fold(0.0f32, |m, x| m.max(x.abs()))
}

/// The weighted grid passes (`solid_grid.wgsl`) against `SolidField`'s: classification with the
/// fill passes and the boundary exactly, the weighted rhs, max divergence and projection within
/// 1e-5 of their scale (f32 on the GPU, f64 in the twin); every GPU pressure solver reaches the
/// tolerance on the CPU's weighted system (and not on the unweighted one).
#[test]
fn weighted_grid_passes_match_cpu_twin() {
    let scene = scene();
    let grid = scene.grid();
    let (before, _) = particles(&scene, 150, 0.0);
    let Some(g) = gpu(&scene, before.len() as u32) else {
        return;
    };
    let (device, queue) = (&g.ctx.device, &g.ctx.queue);
    let mut cpu = SolidField::new(&scene, &grid).expect("obstacles");
    cpu.update(&grid, T0, T0 + DT);
    let sizes = Sizes::new(&grid, before.len() as u64);
    let field = FieldBuffers::new(device, &sizes);
    let params = params_uniform(
        device,
        queue,
        &surge_gpu::gpu_params(&scene, &grid, before.len() as u32, DT as f32),
    );
    let pass = SolidGridPass::new(device);
    // The cell-centre surface: θ 1 and no jump on every face.
    let faces_all: usize = (0..3).map(|a| grid.face_count(a)).sum();
    let theta = surge_gpu::passes::project::unit_theta(device, faces_all);
    let jump = surge_gpu::passes::project::zero_jump(device, faces_all);
    let bind = pass.bind(device, &params, &g.solid, &field, &g.scratch, &theta, &jump);
    let divergence = DivergencePass::new(device);
    let div_bind = divergence.bind(device, &params, &field, &g.scratch);

    let mut bins = surge_cpu::bin::CellBins::default();
    surge_cpu::bin::bin_particles(&grid, &before, &mut bins);
    let cells = grid.cell_count();
    let counts: Vec<u32> = (0..cells).map(|c| bins.count(c)).collect();
    queue.write_buffer(&g.scratch.cell_count, 0, bytemuck::cast_slice(&counts));
    let faces: usize = (0..3).map(|a| grid.face_count(a)).sum();
    let noise = |seed: u64, n: usize| -> Vec<f32> {
        (0..n)
            .map(|i| surge_cpu::seed::jitter(seed, i as u64, 0, 0) * 2.0 - 1.0)
            .collect()
    };
    let velocity = noise(3, faces);
    let pressure: Vec<f32> = noise(4, cells).iter().map(|p| p * 500.0).collect();
    queue.write_buffer(&field.velocity, 0, bytemuck::cast_slice(&velocity));
    queue.write_buffer(&field.pressure, 0, bytemuck::cast_slice(&pressure));

    // Solid fields, classification, boundary, rhs and max divergence in one submission.
    let mut encoder = device.create_command_encoder(&Default::default());
    g.pass.record_grid(&mut encoder, &g.groups, &grid);
    {
        let mut timed = TimedEncoder::new(&mut encoder, None);
        pass.record_classify(&mut timed, &bind, &g.solid, &field, cells as u32);
    }
    pass.record_boundary(&mut encoder, &bind, faces as u32);
    pass.record_rhs(&mut encoder, &bind, cells as u32);
    pass.record_max_partial(&mut encoder, &bind, cells as u32);
    divergence.record_max_final(&mut encoder, &div_bind);
    queue.submit([encoder.finish()]);

    let types: Vec<u32> = read(device, queue, &field.cell_type, cells).expect("readback");
    let mut cpu_types = vec![CellType::Air; cells];
    cpu.classify(&grid, &bins, &mut cpu_types);
    let code = |t: &CellType| match t {
        CellType::Air => 0u32,
        CellType::Fluid => 1,
        CellType::Solid => 2,
    };
    assert_eq!(
        types,
        cpu_types.iter().map(code).collect::<Vec<_>>(),
        "cell types"
    );
    assert!(types.contains(&2), "no solid cell");
    let fluid = types.iter().filter(|&&t| t == 1).count();
    let filled = (0..cells)
        .filter(|&c| types[c] == 1 && counts[c] == 0)
        .count();
    assert!(
        fluid > 20 && filled > 0,
        "{fluid} fluid cells, {filled} filled by the fill passes"
    );

    let mut cpu_v = split(&grid, &velocity);
    cpu.enforce_boundary(&mut cpu_v);
    let gpu_v: Vec<f32> = read(device, queue, &field.velocity, faces).expect("readback");
    assert_eq!(gpu_v, cpu_v.concat(), "boundary");

    let mut cpu_rhs = Vec::new();
    let cpu_div = cpu.pressure_rhs(
        &grid,
        &cpu_v,
        &cpu_types,
        scene.physics.density,
        DT,
        &mut cpu_rhs,
    );
    let cpu_rhs: Vec<f32> = cpu_rhs.iter().map(|&b| b as f32).collect();
    let gpu_rhs: Vec<f32> = read(device, queue, &g.scratch.rhs, cells).expect("readback");
    let err = max_abs_diff(&gpu_rhs, &cpu_rhs);
    assert!(err <= 1e-5 * max_abs(&cpu_rhs), "rhs differs by {err}");
    let scalars: Vec<f32> = read(device, queue, &g.scratch.scalars, 4).expect("readback");
    let gpu_div = f64::from(scalars[3]);
    assert!(
        (gpu_div - cpu_div).abs() <= 1e-5 * cpu_div,
        "max divergence {gpu_div} on the GPU, {cpu_div} on the CPU"
    );

    // The weighted pressure solve, PCG and MGPCG, on these cell types and this rhs.
    let mut system = surge_cpu::pressure::PoissonSystem::default();
    cpu.rebuild_system(&grid, &cpu_types, &mut system);
    let unweighted = surge_cpu::pressure::PoissonSystem::from_cell_types(&grid, &cpu_types);
    let b64: Vec<f64> = gpu_rhs.iter().map(|&b| f64::from(b)).collect();
    let relative = |sys: &surge_cpu::pressure::PoissonSystem, p: &[f32]| {
        let p: Vec<f64> = p.iter().map(|&v| f64::from(v)).collect();
        let mut ap = vec![0.0; p.len()];
        sys.apply(&p, &mut ap);
        let (mut r, mut bn) = (0.0f64, 0.0f64);
        for c in 0..p.len() {
            if sys.diag[c] > 0.0 {
                r = r.max((b64[c] - ap[c]).abs());
                bn = bn.max(b64[c].abs());
            }
        }
        r / bn
    };
    let pressure_pass = surge_gpu::passes::pressure::PressurePass::new(device);
    let pressure_bind =
        pressure_pass.bind_weighted(device, &params, &field, &g.scratch, &g.solid.open);
    for method in [
        surge_core::PressureSolver::Pcg,
        surge_core::PressureSolver::Mgpcg,
        surge_core::PressureSolver::Rbgs,
        surge_core::PressureSolver::Jacobi,
    ] {
        pressure_pass
            .set_solver(queue, method, 1e-5, 1.5)
            .expect("a GPU method");
        queue.write_buffer(
            &field.pressure,
            0,
            bytemuck::cast_slice(&vec![0.0f32; cells]),
        );
        let mut encoder = device.create_command_encoder(&Default::default());
        pressure_pass.record(&mut encoder, &pressure_bind, 4000, cells as u32);
        queue.submit([encoder.finish()]);
        let p: Vec<f32> = read(device, queue, &field.pressure, cells).expect("readback");
        let report =
            surge_gpu::passes::pressure::read_report(device, queue, &g.scratch).expect("report");
        assert!(report.converged, "{method:?}: {report:?}");
        let r = relative(&system, &p);
        assert!(r <= 1e-4, "{method:?}: weighted residual {r}");
        let r0 = relative(&unweighted, &p);
        assert!(
            r0 > 1e-2,
            "{method:?}: the unweighted residual {r0} is small: no weights?"
        );
    }
    queue.write_buffer(&field.pressure, 0, bytemuck::cast_slice(&pressure));

    // Projection of the boundary's output.
    let mut encoder = device.create_command_encoder(&Default::default());
    pass.record_project(&mut encoder, &bind, faces as u32);
    queue.submit([encoder.finish()]);
    let p64: Vec<f64> = pressure.iter().map(|&p| f64::from(p)).collect();
    let mut valid = [0, 1, 2].map(|a| vec![0u8; grid.face_count(a)]);
    cpu.project(
        &grid,
        &cpu_types,
        &p64,
        DT,
        scene.physics.density,
        &mut cpu_v,
        &mut valid,
    );
    let gpu_v: Vec<f32> = read(device, queue, &field.velocity, faces).expect("readback");
    let cpu_v = cpu_v.concat();
    let err = max_abs_diff(&gpu_v, &cpu_v);
    assert!(err <= 1e-5 * max_abs(&cpu_v), "projection differs by {err}");
    let gpu_valid: Vec<u32> = read(device, queue, &field.valid, faces).expect("readback");
    let cpu_valid: Vec<u32> = valid.concat().iter().map(|&v| u32::from(v)).collect();
    assert_eq!(gpu_valid, cpu_valid, "known faces");
}

/// `GpuObstacle` matches the WGSL `Obstacle` of `solid.wgsl` (size and member offsets; a Rust
/// 3-column matrix is three WGSL `vec4` members), and `GpuSolidInfo` matches `SolidInfo`.
#[test]
fn obstacle_structs_match_wgsl_layout() {
    use std::mem::{offset_of, size_of};
    use surge_core::gpu_obstacle::{GpuObstacle, GpuSolidInfo};
    let source = surge_gpu::shader::with_prelude(include_str!("../../../shaders/solid.wgsl"));
    let module = naga::front::wgsl::parse_str(&source).expect("solid.wgsl parses");
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).expect("layout");
    let check = |name: &str, size: usize, members: &[(&str, usize)]| {
        let (handle, ty) = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("struct {name}"));
        assert_eq!(layouter[handle].size as usize, size, "{name}: size");
        let naga::TypeInner::Struct { members: wgsl, .. } = &ty.inner else {
            panic!("{name} is not a struct")
        };
        for (member, offset) in members {
            let m = wgsl
                .iter()
                .find(|m| m.name.as_deref() == Some(*member))
                .unwrap_or_else(|| panic!("{name}.{member}"));
            assert_eq!(m.offset as usize, *offset, "{name}.{member}");
        }
    };
    check(
        "Obstacle",
        size_of::<GpuObstacle>(),
        &[
            ("kind", offset_of!(GpuObstacle, kind)),
            ("shape", offset_of!(GpuObstacle, shape)),
            ("lattice", offset_of!(GpuObstacle, lattice)),
            ("inv_rot1_x", offset_of!(GpuObstacle, inv_rot1)),
            ("rot1_x", offset_of!(GpuObstacle, rot1)),
            ("trans1", offset_of!(GpuObstacle, trans1)),
            ("inv_rot0_x", offset_of!(GpuObstacle, inv_rot0)),
            ("trans0", offset_of!(GpuObstacle, trans0)),
            ("motion_a_x", offset_of!(GpuObstacle, motion_a)),
            ("motion_b", offset_of!(GpuObstacle, motion_b)),
        ],
    );
    check(
        "SolidInfo",
        size_of::<GpuSolidInfo>(),
        &[
            ("count", offset_of!(GpuSolidInfo, count)),
            ("moving", offset_of!(GpuSolidInfo, moving)),
            ("min_open", offset_of!(GpuSolidInfo, min_open)),
            ("margin", offset_of!(GpuSolidInfo, margin)),
        ],
    );
}

/// The in-solid count can count: inside a box that fills the domain no particle can be pushed out,
/// so every one is counted; two counted substeps report the largest substep's count, not the sum.
#[test]
fn particles_left_in_a_solid_are_counted_per_substep() {
    let mut scene = scene();
    scene.obstacles = vec![obstacle(
        ObstacleShape::Box {
            size: [2.0, 1.0, 1.0],
        },
        [0.65, 0.35, 0.25],
        [0.0; 3],
    )];
    let n = 500;
    let Some(g) = gpu(&scene, n as u32) else {
        return;
    };
    let r = |i: u64, a: u32| surge_cpu::seed::jitter(5, i, 0, a);
    let x: Vec<Vec3> = (0..n as u64)
        .map(|i| Vec3::new(r(i, 0) * 1.3, r(i, 1) * 0.7, r(i, 2) * 0.5))
        .collect();
    let (device, queue) = (&g.ctx.device, &g.ctx.queue);
    let chunk = &g.particles.chunks[0];
    queue.write_buffer(&chunk.positions, 0, bytemuck::cast_slice(&to4(&x)));
    queue.write_buffer(
        &g.scratch.status,
        0,
        bytemuck::cast_slice(&[0u32; STATUS_WORDS as usize]),
    );
    let mut encoder = device.create_command_encoder(&Default::default());
    g.pass.record_save(&mut encoder, &g.solid, &g.particles);
    for _ in 0..2 {
        let mut timed = TimedEncoder::new(&mut encoder, None);
        g.pass
            .record_constrain_counted(&mut timed, &g.groups, &g.scratch.status);
    }
    queue.submit([encoder.finish()]);
    let status: Vec<u32> =
        read(device, queue, &g.scratch.status, STATUS_WORDS as usize).expect("readback");
    assert_eq!(
        status[STATUS_PARTICLES_IN_SOLID as usize], n as u32,
        "this substep's count"
    );
    assert_eq!(
        status[STATUS_MOST_IN_SOLID as usize], n as u32,
        "the largest substep's count"
    );
}
