//! Grid passes against their CPU twins on awkward sizes (13×7×5), on the adapter wgpu finds.

use surge_core::{CellType, FluidBox, Grid, Scene};
use surge_cpu::bin::CellBins;
use surge_gpu::GpuContext;
use surge_gpu::buffers::{FieldBuffers, SCALAR_WORDS, ScratchBuffers, Sizes};
use surge_gpu::passes::boundary::BoundaryPass;
use surge_gpu::passes::classify::ClassifyPass;
use surge_gpu::passes::divergence::DivergencePass;
use surge_gpu::passes::extrapolate::ExtrapolatePass;
use surge_gpu::passes::gravity::GravityPass;
use surge_gpu::passes::project::ProjectPass;
use surge_gpu::testing::{params_uniform, read, test_context, upload};

fn scene_13x7x5() -> Scene {
    let mut s = Scene::dam_break();
    s.domain.size = [1.3, 0.7, 0.5];
    s.domain.cell_size = 0.1;
    s.fluid = vec![FluidBox {
        min: [0.0; 3],
        max: [0.6, 0.4, 0.5],
    }];
    s
}

/// Deterministic pseudo-random values in [-1, 1).
fn noise(n: usize, seed: u64) -> Vec<f32> {
    (0..n)
        .map(|i| surge_cpu::seed::jitter(seed, i as u64, 0, 0) * 2.0 - 1.0)
        .collect()
}

/// Gravity: exact agreement (one f32 add per face, same operands).
#[test]
fn gravity_matches_cpu_twin() {
    let Some(ctx) = test_context() else { return };
    let scene = scene_13x7x5();
    let grid = scene.grid();
    let dt = 0.0123f32;
    let counts = [0, 1, 2].map(|a| grid.face_count(a));
    let total: usize = counts.iter().sum();
    let velocity = noise(total, 1);
    // Some faces uninformed (weight 0) so the mask matters.
    let weight: Vec<f32> = noise(total, 2).iter().map(|w| w.max(0.0)).collect();

    let params = params_uniform(
        &ctx.device,
        &ctx.queue,
        &surge_gpu::gpu_params(&scene, &grid, 0, dt),
    );
    let w_buf = upload(&ctx.device, &ctx.queue, "weight", &weight);
    let v_buf = upload(&ctx.device, &ctx.queue, "velocity", &velocity);
    let pass = GravityPass::new(&ctx.device);
    let bg = pass.bind(&ctx.device, &params, &w_buf, &v_buf);
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    pass.record(&mut encoder, &bg, total as u32);
    ctx.queue.submit([encoder.finish()]);
    let gpu: Vec<f32> = read(&ctx.device, &ctx.queue, &v_buf, total).expect("readback");

    let split = |v: &[f32]| {
        let (u, rest) = v.split_at(counts[0]);
        let (vv, w) = rest.split_at(counts[1]);
        [u.to_vec(), vv.to_vec(), w.to_vec()]
    };
    let mut cpu = split(&velocity);
    let g = scene.physics.gravity.map(|x| x as f32);
    surge_cpu::forces::apply_gravity(g, dt, &split(&weight), &mut cpu);
    assert_eq!(gpu, cpu.concat(), "gravity differs from the CPU twin");
}

// ---------------------------------------------------------------------------------------------
// classify, boundary, divergence, project, extrapolate
// ---------------------------------------------------------------------------------------------

/// Word of the max divergence in `ScratchBuffers::scalars` (`SCALAR_MAX_DIVERGENCE` in
/// shaders/shared/common.wgsl).
const SCALAR_MAX_DIVERGENCE: usize = 3;

/// Substep used by every test, s.
const DT: f32 = 0.0123;

/// One test problem: the physics of the 13×7×5 scene on a grid of `dims` cells of 0.1 m.
struct Case {
    scene: Scene,
    grid: Grid,
}

impl Case {
    fn new(dims: [usize; 3]) -> Self {
        Self {
            scene: scene_13x7x5(),
            grid: Grid::new(dims, 0.1),
        }
    }

    /// The awkward sizes every pass runs on: 13×7×5 and a one-cell-thick 13×7×1.
    fn all() -> [Self; 2] {
        [Self::new([13, 7, 5]), Self::new([13, 7, 1])]
    }

    fn cells(&self) -> usize {
        self.grid.cell_count()
    }

    fn face_counts(&self) -> [usize; 3] {
        [0, 1, 2].map(|a| self.grid.face_count(a))
    }

    fn faces(&self) -> usize {
        self.face_counts().iter().sum()
    }

    fn name(&self) -> String {
        let [x, y, z] = self.grid.dims;
        format!("{x}x{y}x{z}")
    }

    /// The uniform block, field and scratch sets of this case.
    fn buffers(&self, ctx: &GpuContext) -> (wgpu::Buffer, FieldBuffers, ScratchBuffers) {
        let params = params_uniform(
            &ctx.device,
            &ctx.queue,
            &surge_gpu::gpu_params(&self.scene, &self.grid, 0, DT),
        );
        let sizes = Sizes::new(&self.grid, 1);
        (
            params,
            FieldBuffers::new(&ctx.device, &sizes),
            ScratchBuffers::new(&ctx.device, &sizes),
        )
    }

    /// A flat face buffer split into the CPU's u, v, w arrays.
    fn split<T: Clone>(&self, v: &[T]) -> [Vec<T>; 3] {
        let [nu, nv, _] = self.face_counts();
        [
            v[..nu].to_vec(),
            v[nu..nu + nv].to_vec(),
            v[nu + nv..].to_vec(),
        ]
    }
}

/// Random cell types (u32 as on the GPU): about half air, half fluid, and with `solid` about one
/// cell in eight solid.
fn random_cell_types(n: usize, seed: u64, solid: bool) -> Vec<u32> {
    (0..n)
        .map(|i| {
            let r = surge_cpu::seed::jitter(seed, i as u64, 1, 0);
            if solid && r < 0.125 {
                2
            } else if r < 0.56 {
                0
            } else {
                1
            }
        })
        .collect()
}

fn cpu_cell_types(types: &[u32]) -> Vec<CellType> {
    types
        .iter()
        .map(|&t| match t {
            0 => CellType::Air,
            1 => CellType::Fluid,
            2 => CellType::Solid,
            other => panic!("cell type {other}"),
        })
        .collect()
}

fn write<T: bytemuck::Pod>(ctx: &GpuContext, buffer: &wgpu::Buffer, data: &[T]) {
    ctx.queue
        .write_buffer(buffer, 0, bytemuck::cast_slice(data));
}

/// Records with `f` into a fresh encoder and submits.
fn submit(ctx: &GpuContext, f: impl FnOnce(&mut wgpu::CommandEncoder)) {
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    f(&mut encoder);
    ctx.queue.submit([encoder.finish()]);
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Largest |a − b| over the largest |b|.
fn relative_error(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(0.0f64, |m, &x| m.max(f64::from(x).abs()));
    let err = a.iter().zip(b).fold(0.0f64, |m, (&x, &y)| {
        m.max((f64::from(x) - f64::from(y)).abs())
    });
    err / scale.max(f64::MIN_POSITIVE)
}

/// Classify: integer output, exact agreement; twice, identical.
#[test]
fn classify_matches_cpu_twin() {
    let Some(ctx) = test_context() else { return };
    let pass = ClassifyPass::new(&ctx.device);
    for case in Case::all() {
        let n = case.cells();
        // 0..=3 particles per cell, about a quarter empty.
        let counts: Vec<u32> = (0..n)
            .map(|c| (surge_cpu::seed::jitter(3, c as u64, 0, 0) * 4.0) as u32)
            .collect();
        let run = || {
            let (params, field, scratch) = case.buffers(&ctx);
            write(&ctx, &scratch.cell_count, &counts);
            // Garbage, so a cell the shader skipped would show.
            write(&ctx, &field.cell_type, &vec![7u32; n]);
            let bg = pass.bind(&ctx.device, &params, &scratch, &field);
            submit(&ctx, |e| pass.record(e, &bg, n as u32));
            read::<u32>(&ctx.device, &ctx.queue, &field.cell_type, n).expect("readback")
        };
        let gpu = run();
        assert_eq!(gpu, run(), "{}: classify is not deterministic", case.name());

        let mut offsets = vec![0u32; n + 1];
        for c in 0..n {
            offsets[c + 1] = offsets[c] + counts[c];
        }
        let bins = CellBins {
            offsets,
            ..Default::default()
        };
        let mut cpu = vec![CellType::Solid; n];
        surge_cpu::classify::classify_cells(&bins, &mut cpu);
        let cpu: Vec<u32> = cpu.iter().map(|&t| t as u32).collect();
        assert_eq!(
            gpu,
            cpu,
            "{}: classify differs from the CPU twin",
            case.name()
        );
    }
}

/// Boundary: faces are either untouched or set to 0, so exact agreement; twice, identical.
#[test]
fn boundary_matches_cpu_twin() {
    let Some(ctx) = test_context() else { return };
    let pass = BoundaryPass::new(&ctx.device);
    for case in Case::all() {
        let (n, faces) = (case.cells(), case.faces());
        let velocity = noise(faces, 4);
        let types = random_cell_types(n, 5, true);
        let run = || {
            let (params, field, _) = case.buffers(&ctx);
            write(&ctx, &field.velocity, &velocity);
            write(&ctx, &field.cell_type, &types);
            let bg = pass.bind(&ctx.device, &params, &field);
            submit(&ctx, |e| pass.record(e, &bg, faces as u32));
            read::<f32>(&ctx.device, &ctx.queue, &field.velocity, faces).expect("readback")
        };
        let gpu = run();
        assert_eq!(
            bits(&gpu),
            bits(&run()),
            "{}: not deterministic",
            case.name()
        );

        let mut cpu = case.split(&velocity);
        surge_cpu::boundary::enforce_solid_boundary(&case.grid, &cpu_cell_types(&types), &mut cpu);
        assert_eq!(
            bits(&gpu),
            bits(&cpu.concat()),
            "{}: boundary differs from the CPU twin",
            case.name()
        );
    }
}

/// Divergence: the f32 net outflow is bit-identical (same subtractions and additions in the same
/// order); the rhs then differs only by the f32 (GPU) vs f64 (CPU) scale and product: 1e-6
/// relative to max |rhs| (a few f32 roundings, ~1.2e-7 each). The max divergence is an exact max
/// of the same f32 values divided by Δx once in f32: 1e-5 relative. A 67×41×31 grid (333
/// workgroup partials) exercises the strided final reduction. Twice, identical bits.
#[test]
fn divergence_matches_cpu_twin() {
    let Some(ctx) = test_context() else { return };
    let pass = DivergencePass::new(&ctx.device);
    let mut cases = Vec::from(Case::all());
    cases.push(Case::new([67, 41, 31]));
    for case in cases {
        let (n, faces) = (case.cells(), case.faces());
        let mut velocity = noise(faces, 6);
        let mut types = random_cell_types(n, 7, true);
        // The largest divergence in the last cell (its +x face is the last u face), so it sits in
        // the last workgroup partial, which a reduction that dropped any would miss.
        types[n - 1] = 1;
        velocity[case.face_counts()[0] - 1] = 50.0;
        let run = || {
            let (params, field, scratch) = case.buffers(&ctx);
            write(&ctx, &field.velocity, &velocity);
            write(&ctx, &field.cell_type, &types);
            // Garbage, so any word the shaders skipped or read uncleared would show.
            write(&ctx, &scratch.rhs, &vec![f32::NAN; n]);
            let partials = Sizes::partial_words(n as u64) as usize;
            write(&ctx, &scratch.reduce_partials, &vec![u32::MAX; partials]);
            write(
                &ctx,
                &scratch.scalars,
                &vec![u32::MAX; SCALAR_WORDS as usize],
            );
            let bg = pass.bind(&ctx.device, &params, &field, &scratch);
            submit(&ctx, |e| {
                pass.record(e, &bg, n as u32);
                pass.record_max_divergence(e, &bg, n as u32);
            });
            let rhs = read::<f32>(&ctx.device, &ctx.queue, &scratch.rhs, n).expect("readback");
            let scalars = read::<f32>(&ctx.device, &ctx.queue, &scratch.scalars, 4).expect("rb");
            (rhs, scalars[SCALAR_MAX_DIVERGENCE])
        };
        let (rhs, max_div) = run();
        let (rhs2, max_div2) = run();
        assert_eq!(
            bits(&rhs),
            bits(&rhs2),
            "{}: rhs not deterministic",
            case.name()
        );
        assert_eq!(max_div.to_bits(), max_div2.to_bits(), "{}", case.name());

        let cpu_velocity = case.split(&velocity);
        let cpu_types = cpu_cell_types(&types);
        let density = case.scene.physics.density;
        let mut cpu_rhs = Vec::new();
        surge_cpu::divergence::pressure_rhs(
            &case.grid,
            &cpu_velocity,
            &cpu_types,
            density,
            f64::from(DT),
            &mut cpu_rhs,
        );
        let cpu_rhs: Vec<f32> = cpu_rhs.iter().map(|&b| b as f32).collect();
        let err = relative_error(&rhs, &cpu_rhs);
        assert!(err <= 1e-6, "{}: rhs relative error {err:e}", case.name());
        for c in 0..n {
            if types[c] != 1 {
                assert_eq!(rhs[c], 0.0, "{}: non-fluid cell {c} has rhs", case.name());
            }
        }

        let cpu_max = surge_cpu::divergence::max_divergence(&case.grid, &cpu_velocity, &cpu_types);
        assert!(cpu_max > 0.0);
        let rel = (f64::from(max_div) - cpu_max).abs() / cpu_max;
        assert!(
            rel <= 1e-5,
            "{}: max divergence {max_div} vs CPU {cpu_max} (relative {rel:e})",
            case.name()
        );
    }
}

/// Max divergence with no fluid cell is 0 (the reduction's identity), not a stale word.
#[test]
fn max_divergence_without_fluid_is_zero() {
    let Some(ctx) = test_context() else { return };
    let pass = DivergencePass::new(&ctx.device);
    let case = Case::new([13, 7, 5]);
    let (params, field, scratch) = case.buffers(&ctx);
    write(&ctx, &field.velocity, &noise(case.faces(), 8));
    write(&ctx, &field.cell_type, &vec![0u32; case.cells()]);
    write(
        &ctx,
        &scratch.scalars,
        &vec![u32::MAX; SCALAR_WORDS as usize],
    );
    let bg = pass.bind(&ctx.device, &params, &field, &scratch);
    submit(&ctx, |e| {
        pass.record_max_divergence(e, &bg, case.cells() as u32)
    });
    let scalars = read::<f32>(&ctx.device, &ctx.queue, &scratch.scalars, 4).expect("readback");
    assert_eq!(scalars[SCALAR_MAX_DIVERGENCE].to_bits(), 0);
}

/// Project: `valid` is integer, exact. Velocities: the GPU computes u − (Δt/(ρΔx))·Δp in f32, the
/// CPU in f64 from the same f32 pressures, then rounds: 1e-6 relative to the largest |u| (a few
/// f32 roundings of O(1) terms, ~1.2e-7 each; per-face relative error is meaningless where the
/// update cancels u). Twice, identical bits.
#[test]
fn project_matches_cpu_twin() {
    let Some(ctx) = test_context() else { return };
    let pass = ProjectPass::new(&ctx.device);
    for case in Case::all() {
        let (n, faces) = (case.cells(), case.faces());
        let velocity = noise(faces, 9);
        let types = random_cell_types(n, 10, true);
        // ±5 kPa: with Δt/(ρΔx) = 1.23e-4 m/(s·Pa) the update is O(1) m/s, like u.
        let pressure: Vec<f32> = noise(n, 11).iter().map(|p| p * 5.0e3).collect();
        let run = || {
            let (params, field, _) = case.buffers(&ctx);
            write(&ctx, &field.velocity, &velocity);
            write(&ctx, &field.cell_type, &types);
            write(&ctx, &field.pressure, &pressure);
            write(&ctx, &field.valid, &vec![5u32; faces]);
            let bg = pass.bind(&ctx.device, &params, &field);
            submit(&ctx, |e| pass.record(e, &bg, faces as u32));
            let v = read::<f32>(&ctx.device, &ctx.queue, &field.velocity, faces).expect("rb");
            let ok = read::<u32>(&ctx.device, &ctx.queue, &field.valid, faces).expect("rb");
            (v, ok)
        };
        let (gpu_v, gpu_ok) = run();
        let (gpu_v2, gpu_ok2) = run();
        assert_eq!(
            bits(&gpu_v),
            bits(&gpu_v2),
            "{}: not deterministic",
            case.name()
        );
        assert_eq!(gpu_ok, gpu_ok2, "{}: not deterministic", case.name());

        let mut cpu_v = case.split(&velocity);
        let mut cpu_ok = [0, 1, 2].map(|a| vec![9u8; case.grid.face_count(a)]);
        let p64: Vec<f64> = pressure.iter().map(|&p| f64::from(p)).collect();
        surge_cpu::project::subtract_pressure_gradient(
            &case.grid,
            &cpu_cell_types(&types),
            &p64,
            f64::from(DT),
            case.scene.physics.density,
            &mut cpu_v,
            &mut cpu_ok,
        );
        let cpu_ok: Vec<u32> = cpu_ok.concat().iter().map(|&o| u32::from(o)).collect();
        assert_eq!(
            gpu_ok,
            cpu_ok,
            "{}: valid differs from the CPU twin",
            case.name()
        );
        assert!(cpu_ok.contains(&0) && cpu_ok.contains(&1));
        let err = relative_error(&gpu_v, &cpu_v.concat());
        assert!(
            err <= 1e-6,
            "{}: velocity relative error {err:e}",
            case.name()
        );
    }
}

/// Extrapolate: same neighbour order, same f32 sums, correctly rounded division: exact bits and
/// flags, for 0 layers (zeroing only), odd and even counts (the result ping-pongs back to the field
/// either way), and enough layers to fill every face. Twice, identical bits.
#[test]
fn extrapolate_matches_cpu_twin() {
    let Some(ctx) = test_context() else { return };
    let pass = ExtrapolatePass::new(&ctx.device);
    for case in Case::all() {
        let faces = case.faces();
        // About one face in eight known: several layers have work to do.
        let valid: Vec<u32> = (0..faces)
            .map(|f| u32::from(surge_cpu::seed::jitter(12, f as u64, 0, 0) < 0.125))
            .collect();
        let velocity = noise(faces, 13);
        for layers in [0, 1, 3, 4, 20] {
            let run = || {
                let (params, field, scratch) = case.buffers(&ctx);
                write(&ctx, &field.velocity, &velocity);
                write(&ctx, &field.valid, &valid);
                write(&ctx, &scratch.extrapolate_values, &vec![f32::NAN; faces]);
                write(&ctx, &scratch.extrapolate_valid, &vec![3u32; faces]);
                let bindings = pass.bind(&ctx.device, &params, &field, &scratch);
                submit(&ctx, |e| pass.record(e, &bindings, faces as u32, layers));
                let v = read::<f32>(&ctx.device, &ctx.queue, &field.velocity, faces).expect("rb");
                let ok = read::<u32>(&ctx.device, &ctx.queue, &field.valid, faces).expect("rb");
                (v, ok)
            };
            let (gpu_v, gpu_ok) = run();
            let (gpu_v2, gpu_ok2) = run();
            let what = format!("{} with {layers} layers", case.name());
            assert_eq!(bits(&gpu_v), bits(&gpu_v2), "{what}: not deterministic");
            assert_eq!(gpu_ok, gpu_ok2, "{what}: not deterministic");

            let mut cpu_v = case.split(&velocity);
            let mut cpu_ok = case.split(&valid.iter().map(|&o| o as u8).collect::<Vec<_>>());
            surge_cpu::extrapolate::extrapolate_velocity(
                &case.grid,
                layers,
                &mut cpu_v,
                &mut cpu_ok,
                &mut Default::default(),
            );
            let cpu_ok: Vec<u32> = cpu_ok.concat().iter().map(|&o| u32::from(o)).collect();
            assert_eq!(gpu_ok, cpu_ok, "{what}: valid differs from the CPU twin");
            assert_eq!(
                bits(&gpu_v),
                bits(&cpu_v.concat()),
                "{what}: velocities differ from the CPU twin"
            );
            if layers == 20 {
                assert!(cpu_ok.iter().all(|&o| o == 1), "{what}: faces left unknown");
            }
        }
    }
}
