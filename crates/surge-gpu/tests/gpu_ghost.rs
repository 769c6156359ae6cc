//! The ghost-fluid free surface's GPU passes (`passes::ghost`, and the pressure and projection
//! passes bound to its outputs) against their CPU twin `surge_cpu::ghost`, on an awkward 13×9×5
//! grid holding a jittered, wavy liquid surface, a droplet and liquid against the walls.
//!
//! Tolerances, and why:
//! - φ: the GPU adds the same terms in the same order in f32, so the sums differ only where the
//!   compiler contracts a multiply-add or the driver's division and square root round otherwise:
//!   within **1e-5 Δx** (measured far below, see the printout).
//! - θ: a ratio of φ values, so its error is that of φ over `φ_fluid − φ_air` (at least about a
//!   tenth of a cell where θ is not clamped): within **1e-3**, and the face weight `1/θ` within
//!   1e-3 relative.
//! - The pressure solve on the ghost-fluid weights matches the CPU's f64 solve of the system with
//!   the ghost-fluid diagonal within **1e-4 relative to max|p|**, as the first-order solve does
//!   (`gpu_pressure.rs`); MGPCG, whose V-cycle gets the ghost-fluid diagonal from `mg_diag`, within
//!   two checks (16 iterations).
//! - The projection with θ matches the CPU's within **1e-5 relative to max|u|** (the update of a
//!   surface face is scaled by up to 1/θ_min = 100, so this is looser than the first-order
//!   projection twin's 1e-6).

use glam::Vec3;
use surge_core::{CellType, FluidBox, FreeSurface, Grid, PressureSolver, Scene};
use surge_cpu::bin::{CellBins, bin_particles};
use surge_cpu::pressure::{PoissonSystem, SolveParams, SolverWorkspace, solve};
use surge_gpu::GpuContext;
use surge_gpu::buffers::{FieldBuffers, ParticleBuffers, ScratchBuffers, Sizes};
use surge_gpu::passes::ghost::{GhostBindings, GhostPass};
use surge_gpu::passes::pressure::{PressurePass, default_omega, read_report};
use surge_gpu::passes::project::ProjectPass;
use surge_gpu::testing::{params_uniform, read, test_context, upload};

const DT: f32 = 0.0123;
const TOLERANCE: f32 = 1e-5;
/// Frames per second of the sloshing runs.
const FPS: f64 = 100.0;

fn scene() -> Scene {
    let mut s = Scene::dam_break();
    s.domain.size = [1.3, 0.9, 0.5];
    s.domain.cell_size = 0.1;
    s.fluid = vec![FluidBox {
        min: [0.0; 3],
        max: [1.3, 0.4, 0.5],
    }];
    s.solver.free_surface = FreeSurface::GhostFluid;
    s
}

/// Eight particles a cell, jittered by up to ±0.1 cell, below the surface
/// y = 4.3 + 0.8 cos(πx/6.5) + 0.3 sin(1.3z) cells (some surface cells hold a particle or two
/// only), and a droplet of three particles up in the air.
fn particles(grid: &Grid) -> Vec<Vec3> {
    let dx = grid.dx;
    let [nx, ny, nz] = grid.dims;
    let mut out = Vec::new();
    let mut id = 0u64;
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                for s in 0..8 {
                    id += 1;
                    let jit = |a: u32| (surge_cpu::seed::jitter(77, id, a, 0) - 0.5) * 0.2;
                    let x = i as f32 + 0.25 + 0.5 * (s % 2) as f32 + jit(0);
                    let y = j as f32 + 0.25 + 0.5 * ((s / 2) % 2) as f32 + jit(1);
                    let z = k as f32 + 0.25 + 0.5 * (s / 4) as f32 + jit(2);
                    let eta =
                        4.3 + 0.8 * (std::f32::consts::PI * x / 6.5).cos() + 0.3 * (1.3 * z).sin();
                    if y < eta {
                        out.push(Vec3::new(x, y, z) * dx);
                    }
                }
            }
        }
    }
    for p in [[9.1, 7.9, 2.2], [9.3, 7.7, 2.4], [9.2, 7.95, 2.1]] {
        out.push(Vec3::from_array(p) * dx);
    }
    out
}

struct State {
    grid: Grid,
    positions: Vec<Vec3>,
    bins: CellBins,
    types: Vec<CellType>,
    phi: Vec<f32>,
}

fn state() -> State {
    let scene = scene();
    let grid = scene.grid();
    let positions = particles(&grid);
    let mut bins = CellBins::default();
    bin_particles(&grid, &positions, &mut bins);
    let mut types = vec![CellType::Air; grid.cell_count()];
    surge_cpu::classify::classify_cells(&bins, &mut types);
    let mut phi = Vec::new();
    surge_cpu::ghost::cell_phi(&grid, &types, &positions, &bins, 8, &mut phi);
    State {
        grid,
        positions,
        bins,
        types,
        phi,
    }
}

fn write<T: bytemuck::Pod>(ctx: &GpuContext, buffer: &wgpu::Buffer, data: &[T]) {
    ctx.queue
        .write_buffer(buffer, 0, bytemuck::cast_slice(data));
}

fn submit(ctx: &GpuContext, record: impl FnOnce(&mut wgpu::CommandEncoder)) {
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    record(&mut encoder);
    ctx.queue.submit([encoder.finish()]);
}

/// The GPU sets of the state (particles in chunks of at most `chunk` particles), with the
/// positions, bins and cell types written, and the ghost pass bound and recorded.
struct Gpu {
    params: wgpu::Buffer,
    field: FieldBuffers,
    scratch: ScratchBuffers,
    ghost: GhostBindings,
    chunks: usize,
}

fn run_ghost(ctx: &GpuContext, pass: &GhostPass, st: &State, chunk: u64) -> Gpu {
    let scene = scene();
    let grid = st.grid;
    let n = st.positions.len();
    let mut limits = ctx.device.limits();
    limits.max_storage_buffer_binding_size = chunk * 16;
    let sizes = Sizes::new(&grid, n as u64).with_limits(&limits);
    let particles = ParticleBuffers::new(&ctx.device, &sizes);
    let field = FieldBuffers::new(&ctx.device, &sizes);
    let scratch = ScratchBuffers::new(&ctx.device, &sizes);
    let params = params_uniform(
        &ctx.device,
        &ctx.queue,
        &surge_gpu::gpu_params(&scene, &grid, n as u32, DT),
    );
    let xyzw: Vec<[f32; 4]> = st.positions.iter().map(|p| [p.x, p.y, p.z, 1.0]).collect();
    for c in &particles.chunks {
        let r = c.range();
        write(ctx, &c.positions, &xyzw[r.start as usize..r.end as usize]);
    }
    write(ctx, &scratch.cell_offset, &st.bins.offsets);
    write(ctx, &particles.sorted, &st.bins.indices);
    let codes: Vec<u32> = st.types.iter().map(|&t| t as u32).collect();
    write(ctx, &field.cell_type, &codes);
    let faces = (0..3).map(|a| grid.face_count(a)).sum::<usize>();
    let open = upload(&ctx.device, &ctx.queue, "open", &vec![1.0f32; faces]);
    let ghost = pass.bind(
        &ctx.device,
        &params,
        surge_core::surface::ghost_radii(grid.dx, 8),
        &particles,
        &field,
        &scratch,
        &open,
        (None, [0.0, -1.0, 0.0]),
        (grid.cell_count() as u64, faces as u64),
    );
    // Stale values everywhere the pass writes: it must need nothing cleared.
    write(ctx, &ghost.acc, &vec![f32::NAN; 4 * grid.cell_count()]);
    write(ctx, &ghost.phi, &vec![f32::NAN; grid.cell_count()]);
    write(ctx, &ghost.theta, &vec![f32::NAN; faces]);
    submit(ctx, |e| {
        pass.record(e, &ghost, grid.cell_count() as u32, faces as u32)
    });
    Gpu {
        params,
        field,
        scratch,
        ghost,
        chunks: particles.chunks.len(),
    }
}

/// θ of every face (u, then v, then w) from the CPU's φ, 1 on walls.
fn cpu_theta(st: &State) -> Vec<f32> {
    let g = st.grid;
    let mut out = Vec::new();
    for axis in 0..3 {
        let fd = g.face_dims(axis);
        for k in 0..fd[2] {
            for j in 0..fd[1] {
                for i in 0..fd[0] {
                    let f = [i, j, k];
                    if f[axis] == 0 || f[axis] == g.dims[axis] {
                        out.push(1.0);
                        continue;
                    }
                    let mut lo = f;
                    lo[axis] -= 1;
                    let a = g.cell_index(lo[0], lo[1], lo[2]);
                    let b = g.cell_index(i, j, k);
                    out.push(surge_cpu::ghost::face_theta(&st.types, &st.phi, a, b));
                }
            }
        }
    }
    out
}

#[test]
fn ghost_level_set_and_faces_match_cpu_twin() {
    let Some(ctx) = test_context() else { return };
    let pass = GhostPass::new(&ctx.device);
    let st = state();
    let dx = st.grid.dx;
    let theta = cpu_theta(&st);
    let faces = theta.len();
    // The state exercises every branch of θ.
    let surface = theta.iter().filter(|&&t| t != 1.0).count();
    let clamped = theta
        .iter()
        .filter(|&&t| t == surge_cpu::ghost::THETA_MIN)
        .count();
    assert!(
        surface > 50 && clamped > 0,
        "{surface} surface faces, {clamped} at θ_min"
    );
    for chunk in [1 << 20, 1000] {
        let gpu = run_ghost(&ctx, &pass, &st, chunk);
        let phi: Vec<f32> =
            read(&ctx.device, &ctx.queue, &gpu.ghost.phi, st.phi.len()).expect("phi");
        let g_theta: Vec<f32> =
            read(&ctx.device, &ctx.queue, &gpu.ghost.theta, faces).expect("theta");
        let weight: Vec<f32> =
            read(&ctx.device, &ctx.queue, &gpu.ghost.weight, faces).expect("weight");
        let dphi = phi
            .iter()
            .zip(&st.phi)
            .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
        let dtheta = g_theta
            .iter()
            .zip(&theta)
            .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
        let dweight = weight
            .iter()
            .zip(&theta)
            .fold(0.0f32, |m, (w, t)| m.max((w * t - 1.0).abs()));
        eprintln!(
            "{} chunk(s): max |Δφ| = {:.2e} Δx, max |Δθ| = {dtheta:.2e}, max |w·θ_cpu − 1| = {dweight:.2e} ({surface} surface faces, {clamped} at θ_min)",
            gpu.chunks,
            dphi / dx
        );
        assert!(
            chunk > 2000 || gpu.chunks > 1,
            "the small chunks split the particles"
        );
        assert!(dphi <= 1e-5 * dx, "φ differs by {dphi} m");
        assert!(dtheta <= 1e-3, "θ differs by {dtheta}");
        assert!(dweight <= 1e-3, "weights differ by {dweight}");
        // Off the surface the weight is exactly the open fraction, 1.
        for (f, (&w, &t)) in weight.iter().zip(&theta).enumerate() {
            if t == 1.0 {
                assert_eq!(w, 1.0, "face {f}");
            }
        }
    }
}

#[test]
fn ghost_pressure_solve_and_projection_match_cpu_twin() {
    let Some(ctx) = test_context() else { return };
    let ghost_pass = GhostPass::new(&ctx.device);
    let pressure = PressurePass::new(&ctx.device);
    let project = ProjectPass::new(&ctx.device);
    let st = state();
    let grid = st.grid;
    let n = grid.cell_count();
    let gpu = run_ghost(&ctx, &ghost_pass, &st, 1 << 20);

    // The CPU's ghost-fluid system and its f64 reference solution.
    let mut sys = PoissonSystem::from_cell_types(&grid, &st.types);
    let first_order = sys.diag.clone();
    surge_cpu::ghost::add_ghost_diagonal(&mut sys, &grid, &st.types, &st.phi, None);
    assert!(
        sys.diag.iter().zip(&first_order).any(|(a, b)| a > b),
        "the ghost diagonal changed nothing"
    );
    let rhs: Vec<f32> = (0..n)
        .map(|c| 100.0 * (surge_cpu::seed::jitter(5, c as u64, 0, 0) * 2.0 - 1.0))
        .collect();
    let b: Vec<f64> = rhs.iter().map(|&v| f64::from(v)).collect();
    let mut reference = vec![0.0; n];
    let prm = SolveParams {
        method: PressureSolver::Pcg,
        tolerance: 1e-10,
        max_iterations: 10_000,
        sor_omega: None,
    };
    solve(
        &sys,
        &b,
        &mut reference,
        &prm,
        &mut SolverWorkspace::default(),
    );
    let scale = reference.iter().fold(0.0f64, |m, x| m.max(x.abs()));

    let mut bindings = pressure.bind_weighted(
        &ctx.device,
        &gpu.params,
        &gpu.field,
        &gpu.scratch,
        &gpu.ghost.weight,
    );
    // MGPCG's V-cycle on the ghost-fluid operator, as GpuSimulation binds it.
    bindings.set_fine_hook(ghost_pass.fine_hook(&gpu.ghost));
    let mut p_gpu = Vec::new();
    for method in [
        PressureSolver::Jacobi,
        PressureSolver::Rbgs,
        PressureSolver::Pcg,
        PressureSolver::Mgpcg,
    ] {
        write(&ctx, &gpu.scratch.rhs, &rhs);
        write(&ctx, &gpu.field.pressure, &vec![0.0f32; n]);
        pressure
            .set_solver(&ctx.queue, method, TOLERANCE, default_omega(grid.dims))
            .expect("a GPU method");
        submit(&ctx, |e| pressure.record(e, &bindings, 2000, n as u32));
        let p: Vec<f32> = read(&ctx.device, &ctx.queue, &gpu.field.pressure, n).expect("p");
        let report = read_report(&ctx.device, &ctx.queue, &gpu.scratch).expect("report");
        let diff = p
            .iter()
            .zip(&reference)
            .fold(0.0f64, |m, (&g, &c)| m.max((f64::from(g) - c).abs()))
            / scale;
        eprintln!("{method:?}: {report:?}, |p − p_cpu| / max|p| = {diff:.2e}");
        assert!(report.converged, "{method:?}: {report:?}");
        assert!(diff <= 1e-4, "{method:?}: relative difference {diff:e}");
        if method == PressureSolver::Mgpcg {
            // With the ghost-fluid diagonal in its V-cycle (measured: one check, 8 iterations);
            // the first-order V-cycle took 88 on this state.
            assert!(
                report.iterations <= 16,
                "MGPCG took {} iterations",
                report.iterations
            );
        }
        p_gpu = p;
    }

    // The projection of the last solve's pressure, with θ, against the CPU's.
    let faces = (0..3).map(|a| grid.face_count(a)).sum::<usize>();
    let velocity: Vec<f32> = (0..faces)
        .map(|f| surge_cpu::seed::jitter(9, f as u64, 0, 0) * 2.0 - 1.0)
        .collect();
    write(&ctx, &gpu.field.velocity, &velocity);
    write(&ctx, &gpu.field.valid, &vec![5u32; faces]);
    let bg = project.bind_ghost(&ctx.device, &gpu.params, &gpu.field, &gpu.ghost.theta, None);
    submit(&ctx, |e| project.record(e, &bg, faces as u32));
    let v_gpu: Vec<f32> = read(&ctx.device, &ctx.queue, &gpu.field.velocity, faces).expect("u");
    let counts = [0, 1, 2].map(|a| grid.face_count(a));
    let mut v_cpu = [
        velocity[..counts[0]].to_vec(),
        velocity[counts[0]..counts[0] + counts[1]].to_vec(),
        velocity[counts[0] + counts[1]..].to_vec(),
    ];
    let mut valid = [0, 1, 2].map(|a| vec![0u8; grid.face_count(a)]);
    let p64: Vec<f64> = p_gpu.iter().map(|&p| f64::from(p)).collect();
    let s = scene();
    surge_cpu::project::subtract_pressure_gradient_ghost(
        &grid,
        &st.types,
        &p64,
        &surge_cpu::ghost::Interface {
            phi: Some(&st.phi),
            jump: None,
        },
        f64::from(DT),
        s.physics.density,
        &mut v_cpu,
        &mut valid,
    );
    let v_cpu = v_cpu.concat();
    let umax = v_cpu.iter().fold(0.0f32, |m, x| m.max(x.abs()));
    let err = v_gpu
        .iter()
        .zip(&v_cpu)
        .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()))
        / umax;
    // The first-order update of the same pressure, to show θ mattered.
    let mut v_first = [
        velocity[..counts[0]].to_vec(),
        velocity[counts[0]..counts[0] + counts[1]].to_vec(),
        velocity[counts[0] + counts[1]..].to_vec(),
    ];
    surge_cpu::project::subtract_pressure_gradient(
        &grid,
        &st.types,
        &p64,
        f64::from(DT),
        s.physics.density,
        &mut v_first,
        &mut valid,
    );
    let moved = v_first
        .concat()
        .iter()
        .zip(&v_cpu)
        .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()))
        / umax;
    eprintln!(
        "projection: GPU vs CPU {err:.2e}, ghost vs first order {moved:.2e} (of max|u| {umax})"
    );
    assert!(err <= 1e-5, "projection relative error {err:e}");
    assert!(moved > 1e-3, "θ changed the projection by only {moved:e}");
}

/// The ghost-fluid step end to end on both backends: the sloshing tank of docs/NUMERICS.md,
/// "Validation cases", case 3 on a coarse 32-cell grid at 1.5 cells of amplitude (4.7 mm), without
/// the volume correction (`surge-cpu/tests/physics.rs` says why): the GPU's period must match the
/// CPU's within 0.5 % (f32 solves against f64, the same passes) and both lie within 2 % of linear
/// theory. The first-order condition at this amplitude is printed for comparison. 100 frames a
/// second (one substep each, 72 frames; the CPU test's 400 cost lavapipe four times as much).
#[test]
fn ghost_fluid_sloshing_period_on_gpu_matches_cpu() {
    let Some(ctx) = test_context() else { return };
    let t0 = std::time::Instant::now();
    let run_cpu = |surface: FreeSurface| {
        let mut case = surge_core::reference::Sloshing::new(32, 1.5 * 0.1 / 32.0);
        case.scene.solver.free_surface = surface;
        case.scene.physics.volume_correction = 0.0;
        case.scene.time.fps = FPS;
        let v = vec![Vec3::ZERO; case.positions.len()];
        let mut sim =
            surge_cpu::CpuSimulation::from_particles(&case.scene, case.positions.clone(), v)
                .expect("valid");
        let mut samples = vec![(0.0, case.signal(sim.positions()))];
        while sim.time() < 0.72 {
            sim.advance_frame().expect("stable");
            samples.push((sim.time(), case.signal(sim.positions())));
        }
        (
            surge_core::reference::period_from_zero_crossings(&samples),
            case.linear_period(),
        )
    };
    let (cpu, theory) = run_cpu(FreeSurface::GhostFluid);
    let (first_order, _) = run_cpu(FreeSurface::CellCentre);
    let cpu = cpu.expect("CPU: four zero crossings");

    let mut case = surge_core::reference::Sloshing::new(32, 1.5 * 0.1 / 32.0);
    case.scene.solver.free_surface = FreeSurface::GhostFluid;
    case.scene.physics.volume_correction = 0.0;
    case.scene.time.fps = FPS;
    case.scene.solver.pressure = PressureSolver::Mgpcg;
    let v = vec![Vec3::ZERO; case.positions.len()];
    let mut sim = surge_gpu::GpuSimulation::from_particles(
        &ctx.device,
        &ctx.queue,
        &case.scene,
        &case.positions,
        &v,
    )
    .expect("valid scene");
    let mut samples = vec![(0.0, case.signal(&case.positions))];
    let mut worst_residual = 0.0f64;
    while sim.time() < 0.72 {
        let stats = sim.frame(&ctx.device, &ctx.queue, None).expect("stable");
        worst_residual = worst_residual.max(stats.pressure_residual);
        let (p, _) = sim
            .read_particles(&ctx.device, &ctx.queue)
            .expect("readback");
        samples.push((sim.time(), case.signal(&p)));
    }
    let gpu = surge_core::reference::period_from_zero_crossings(&samples)
        .expect("GPU: four zero crossings");
    let rel = |t: f64| (t - theory) / theory * 100.0;
    eprintln!(
        "32-cell sloshing, a = 1.5 cells: ghost fluid GPU {gpu:.5} s ({:+.2} %), CPU {cpu:.5} s ({:+.2} %); cell centre CPU {}; theory {theory:.5} s; worst GPU residual {worst_residual:.1e} ({:.1} s)",
        rel(gpu),
        rel(cpu),
        first_order.map_or("no period".into(), |t| format!(
            "{t:.5} s ({:+.2} %)",
            rel(t)
        )),
        t0.elapsed().as_secs_f64()
    );
    assert!(
        (gpu - cpu).abs() / cpu < 0.005,
        "GPU {gpu} s vs CPU {cpu} s"
    );
    assert!(
        rel(gpu).abs() < 2.0 && rel(cpu).abs() < 2.0,
        "periods off theory"
    );
}

/// Still water with the ghost-fluid surface on the GPU, as `hydrostatic_rest_ghost_fluid_*` on the
/// CPU (`surge-cpu/tests/physics.rs`): the 32-cell sloshing tank at zero amplitude, particles on
/// the seeded lattice, 0.5 s. The liquid stays at rest (below 1e-5 m/s, docs/ARCHITECTURE.md,
/// "Targets") and every fluid cell's pressure is ρg(H + δ − y) with |δ| < 0.1Δx, the surface the
/// level set places 0.014Δx above H (the CPU's figure; the GPU's is printed).
#[test]
fn ghost_fluid_still_water_stays_at_rest_on_gpu() {
    let Some(ctx) = test_context() else { return };
    let case = surge_core::reference::Sloshing::new(32, 0.0);
    let mut scene = case.scene.clone();
    scene.solver.free_surface = FreeSurface::GhostFluid;
    scene.solver.pressure = PressureSolver::Mgpcg;
    scene.time.fps = 30.0;
    let v = vec![Vec3::ZERO; case.positions.len()];
    let mut sim = surge_gpu::GpuSimulation::from_particles(
        &ctx.device,
        &ctx.queue,
        &scene,
        &case.positions,
        &v,
    )
    .expect("valid scene");
    let mut worst = 0.0f64;
    for _ in 0..15 {
        let stats = sim.frame(&ctx.device, &ctx.queue, None).expect("stable");
        worst = worst.max(stats.max_speed);
    }
    let grid = sim.grid();
    let pressure: Vec<f32> = read(
        &ctx.device,
        &ctx.queue,
        &sim.field().pressure,
        grid.cell_count(),
    )
    .expect("pressure");
    let types: Vec<u32> = read(
        &ctx.device,
        &ctx.queue,
        &sim.field().cell_type,
        grid.cell_count(),
    )
    .expect("cell types");
    let (dx, h) = (scene.domain.cell_size, case.depth);
    let rho_g = scene.physics.density * surge_core::reference::G;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for c in 0..grid.cell_count() {
        if types[c] != CellType::Fluid as u32 {
            continue;
        }
        let y = (grid.cell_coords(c)[1] as f64 + 0.5) * dx;
        let delta = f64::from(pressure[c]) / rho_g - (h - y);
        lo = lo.min(delta);
        hi = hi.max(delta);
    }
    eprintln!(
        "GPU ghost-fluid still water: max speed {worst:.3e} m/s, δ in [{:.4}, {:.4}] Δx",
        lo / dx,
        hi / dx
    );
    assert!(worst < 1e-5, "spurious speed {worst} m/s");
    assert!(lo > -0.1 * dx && hi < 0.1 * dx, "δ in [{lo}, {hi}] m");
}
