//! Particle passes (advect, bin, P2G, G2P) against their CPU twins on awkward sizes (13×7×5 grids,
//! particle counts that are not multiples of 256), on the adapter wgpu finds. Each pass also runs
//! twice on the same input and must give bit-identical output. Each per-particle pass also runs with
//! the particles split into chunks (as on a device with small buffer limits) against one chunk.

use glam::Vec3;
use surge_core::gpu::GpuParams;
use surge_core::{FluidBox, Grid, Kernel, Scene, Transfer};
use surge_cpu::bin::{CellBins, bin_particles};
use surge_cpu::field::FaceArrays;
use surge_gpu::GpuContext;
use surge_gpu::buffers::{
    FieldBuffers, ParticleBuffers, ParticleChunk, STATUS_WORDS, ScratchBuffers, Sizes,
};
use surge_gpu::passes::advect::AdvectPass;
use surge_gpu::passes::bin::BinPass;
use surge_gpu::passes::g2p::G2pPass;
use surge_gpu::passes::max_speed::MaxSpeedPass;
use surge_gpu::passes::p2g::P2gPass;
use surge_gpu::testing::{params_uniform, read, test_context};

/// Status word indices (shaders/shared/common.wgsl).
const STATUS_NAN_VELOCITY: usize = 0;
const STATUS_FIRST_BAD_PARTICLE: usize = 2;
const STATUS_MAX_SPEED: usize = 3;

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

/// Deterministic pseudo-random values in [0, 1).
fn uniform(n: usize, seed: u64) -> Vec<f32> {
    (0..n)
        .map(|i| surge_cpu::seed::jitter(seed, i as u64, 0, 0))
        .collect()
}

/// Deterministic pseudo-random values in [-1, 1).
fn noise(n: usize, seed: u64) -> Vec<f32> {
    uniform(n, seed).iter().map(|u| u * 2.0 - 1.0).collect()
}

/// `n` positions (world metres) spread over the grid's extent widened by `pad` cells on each side
/// (pad > 0 puts some outside the domain, to exercise clamping).
fn positions(grid: &Grid, n: usize, seed: u64, pad: f32) -> Vec<Vec3> {
    let ext = grid.extent();
    let r: Vec<Vec<f32>> = (0..3).map(|a| uniform(n, seed + a as u64)).collect();
    (0..n)
        .map(|p| {
            Vec3::from_array(std::array::from_fn(|a| {
                let lo = -pad * grid.dx;
                lo + r[a][p] * (ext[a] - 2.0 * lo)
            }))
        })
        .collect()
}

fn vectors(n: usize, seed: u64, scale: f32) -> Vec<Vec3> {
    let r: Vec<Vec<f32>> = (0..3).map(|a| noise(n, seed + 10 * a as u64)).collect();
    (0..n)
        .map(|p| Vec3::new(r[0][p], r[1][p], r[2][p]) * scale)
        .collect()
}

fn vec4s(v: &[Vec3], w: f32) -> Vec<[f32; 4]> {
    v.iter().map(|x| [x.x, x.y, x.z, w]).collect()
}

fn xyz(v: &[[f32; 4]]) -> Vec<Vec3> {
    v.iter().map(|x| Vec3::new(x[0], x[1], x[2])).collect()
}

/// Face arrays u, v, w of random values in [-scale, scale).
fn face_noise(grid: &Grid, seed: u64, scale: f32) -> FaceArrays {
    [0, 1, 2].map(|a| {
        noise(grid.face_count(a), seed + a as u64)
            .iter()
            .map(|x| x * scale)
            .collect()
    })
}

/// The three buffer sets of `grid` for `n` particles, status initialised as the host does.
struct Sets {
    particles: ParticleBuffers,
    field: FieldBuffers,
    scratch: ScratchBuffers,
}

fn sets(ctx: &GpuContext, grid: &Grid, n: usize) -> Sets {
    sets_of(ctx, Sizes::new(grid, n as u64))
}

/// The buffer sets of `sizes` (chunked as `sizes` says), status initialised as the host does.
fn sets_of(ctx: &GpuContext, sizes: Sizes) -> Sets {
    let s = Sets {
        particles: ParticleBuffers::new(&ctx.device, &sizes),
        field: FieldBuffers::new(&ctx.device, &sizes),
        scratch: ScratchBuffers::new(&ctx.device, &sizes),
    };
    reset_status(ctx, &s);
    s
}

fn reset_status(ctx: &GpuContext, s: &Sets) {
    let mut status = [0u32; STATUS_WORDS as usize];
    status[STATUS_FIRST_BAD_PARTICLE] = u32::MAX;
    write(ctx, &s.scratch.status, &status);
}

fn write<T: bytemuck::Pod>(ctx: &GpuContext, buffer: &wgpu::Buffer, data: &[T]) {
    ctx.queue
        .write_buffer(buffer, 0, bytemuck::cast_slice(data));
}

/// Which per-particle buffer of a chunk.
#[derive(Clone, Copy, Debug)]
enum PerParticle {
    Positions,
    Velocities,
}
use PerParticle::{Positions, Velocities};

fn chunk_buffer(chunk: &ParticleChunk, which: PerParticle) -> &wgpu::Buffer {
    match which {
        Positions => &chunk.positions,
        Velocities => &chunk.velocities,
    }
}

/// Writes one `vec4` per particle (global order) into the chunks' buffers.
fn write_chunks(ctx: &GpuContext, p: &ParticleBuffers, which: PerParticle, data: &[[f32; 4]]) {
    for chunk in &p.chunks {
        let r = chunk.range();
        write(
            ctx,
            chunk_buffer(chunk, which),
            &data[r.start as usize..r.end as usize],
        );
    }
}

/// Reads one `vec4` per particle back from the chunks, in global order.
fn read_chunks(ctx: &GpuContext, p: &ParticleBuffers, which: PerParticle) -> Vec<[f32; 4]> {
    p.chunks
        .iter()
        .flat_map(|c| get::<[f32; 4]>(ctx, chunk_buffer(c, which), c.count as usize))
        .collect()
}

/// Writes APIC vectors given in the unchunked layout (c_u of all n particles, then c_v, then c_w)
/// into the chunks (each: its c_u block, c_v block, c_w block).
fn write_affine(ctx: &GpuContext, p: &ParticleBuffers, flat: &[[f32; 4]]) {
    let n = p.capacity as usize;
    for chunk in &p.chunks {
        let r = chunk.first as usize..chunk.range().end as usize;
        let local: Vec<[f32; 4]> = (0..3)
            .flat_map(|a| flat[a * n + r.start..a * n + r.end].to_vec())
            .collect();
        write(ctx, &chunk.affine, &local);
    }
}

/// Reads the APIC vectors back in the unchunked layout (see [`write_affine`]).
fn read_affine(ctx: &GpuContext, p: &ParticleBuffers) -> Vec<[f32; 4]> {
    let local: Vec<Vec<[f32; 4]>> = p
        .chunks
        .iter()
        .map(|c| get::<[f32; 4]>(ctx, &c.affine, 3 * c.count as usize))
        .collect();
    (0..3)
        .flat_map(|a| {
            p.chunks.iter().zip(&local).flat_map(move |(c, l)| {
                l[a * c.count as usize..(a + 1) * c.count as usize].to_vec()
            })
        })
        .collect()
}

fn get<T: bytemuck::Pod>(ctx: &GpuContext, buffer: &wgpu::Buffer, n: usize) -> Vec<T> {
    read(&ctx.device, &ctx.queue, buffer, n).expect("readback")
}

fn submit(ctx: &GpuContext, record: impl FnOnce(&mut wgpu::CommandEncoder)) {
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    record(&mut encoder);
    ctx.queue.submit([encoder.finish()]);
}

fn params(scene: &Scene, grid: &Grid, n: usize, dt: f32) -> GpuParams {
    surge_gpu::gpu_params(scene, grid, n as u32, dt)
}

/// Face arrays flattened as the GPU holds them (u, then v, then w).
fn concat(a: &FaceArrays) -> Vec<f32> {
    a.concat()
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Distance in units in the last place between two finite f32 of the same sign (or |a − b| in
/// ulps of the larger magnitude otherwise).
fn ulps(a: f32, b: f32) -> u32 {
    if a.signum() == b.signum() {
        a.to_bits().abs_diff(b.to_bits())
    } else {
        ((a - b).abs() / (a.abs().max(b.abs()) * f32::EPSILON)).ceil() as u32
    }
}

/// Advection: positions within 8 ulps of the CPU's. Same operations in the same order; the only
/// difference is that the GPU compiler may fuse a·b + c into one FMA (rounded once), which moves the
/// trilinear sums and the RK2 update by an ulp or so each.
#[test]
fn advect_matches_cpu_twin() {
    let Some(ctx) = test_context() else { return };
    let scene = scene_13x7x5();
    let grid = scene.grid();
    let n = 3001;
    let dt = 0.05; // up to ~1 cell per substep at |u| ~ 2 m/s
    let velocity = face_noise(&grid, 3, 2.0);
    let start = positions(&grid, n, 7, 0.5);
    let p = params(&scene, &grid, n, dt);
    let uniform = params_uniform(&ctx.device, &ctx.queue, &p);
    let s = sets(&ctx, &grid, n);
    write(&ctx, &s.field.velocity, &concat(&velocity));
    let pass = AdvectPass::new(&ctx.device);
    let bg = pass.bind(&ctx.device, &uniform, &s.particles, &s.field, &s.scratch);
    let run = || {
        write_chunks(&ctx, &s.particles, Positions, &vec4s(&start, 1.0));
        submit(&ctx, |e| pass.record(e, &bg));
        read_chunks(&ctx, &s.particles, Positions)
    };
    let first = run();
    let second = run();
    assert_eq!(
        bits(first.as_flattened()),
        bits(second.as_flattened()),
        "advection is not deterministic"
    );
    assert!(first.iter().all(|x| x[3] == 1.0), "w of positions kept");

    let mut cpu = start.clone();
    surge_cpu::advect::advect_particles(&grid, &velocity, dt, &mut cpu);
    let gpu = xyz(&first);
    let mut worst = 0;
    for (i, (g, c)) in gpu.iter().zip(&cpu).enumerate() {
        for a in 0..3 {
            let d = ulps(g[a], c[a]);
            worst = worst.max(d);
            assert!(
                d <= 8,
                "particle {i} axis {a}: gpu {} cpu {} ({d} ulps)",
                g[a],
                c[a]
            );
        }
    }
    eprintln!("advect: worst {worst} ulps");
    let status: Vec<u32> = get(&ctx, &s.scratch.status, STATUS_WORDS as usize);
    assert_eq!(status[STATUS_NAN_VELOCITY], 0, "no NaN reported");
}

/// A NaN position (advect) and a NaN velocity (G2P, FLIP reads it) raise the status flag and
/// name the first bad particle.
#[test]
fn nan_sets_status() {
    let Some(ctx) = test_context() else { return };
    let mut scene = scene_13x7x5();
    scene.solver.transfer = Transfer::Flip;
    let grid = scene.grid();
    let n = 300;
    let p = params(&scene, &grid, n, 0.01);
    let uniform = params_uniform(&ctx.device, &ctx.queue, &p);
    let s = sets(&ctx, &grid, n);
    write(&ctx, &s.field.velocity, &concat(&face_noise(&grid, 1, 1.0)));
    write(
        &ctx,
        &s.field.velocity_old,
        &concat(&face_noise(&grid, 2, 1.0)),
    );
    let mut x = positions(&grid, n, 5, 0.0);
    for bad in [211, 17, 123] {
        x[bad] = Vec3::new(f32::NAN, 0.3, 0.2);
    }
    write_chunks(&ctx, &s.particles, Positions, &vec4s(&x, 1.0));
    let advect = AdvectPass::new(&ctx.device);
    let bg = advect.bind(&ctx.device, &uniform, &s.particles, &s.field, &s.scratch);
    submit(&ctx, |e| advect.record(e, &bg));
    let status: Vec<u32> = get(&ctx, &s.scratch.status, STATUS_WORDS as usize);
    assert_eq!(status[STATUS_NAN_VELOCITY], 1, "advect flags NaN");
    assert_eq!(
        status[STATUS_FIRST_BAD_PARTICLE], 17,
        "advect names particle 17"
    );

    reset_status(&ctx, &s);
    let x = positions(&grid, n, 5, 0.0);
    let mut v = vectors(n, 9, 1.0);
    v[250] = Vec3::new(0.0, f32::INFINITY, 0.0);
    v[42] = Vec3::new(f32::NAN, 0.0, 0.0);
    write_chunks(&ctx, &s.particles, Positions, &vec4s(&x, 1.0));
    write_chunks(&ctx, &s.particles, Velocities, &vec4s(&v, 0.0));
    let g2p = G2pPass::new(&ctx.device);
    let bg = g2p.bind(&ctx.device, &uniform, &s.particles, &s.field, &s.scratch);
    submit(&ctx, |e| g2p.record(e, &bg));
    let status: Vec<u32> = get(&ctx, &s.scratch.status, STATUS_WORDS as usize);
    assert_eq!(status[STATUS_NAN_VELOCITY], 1, "g2p flags NaN");
    assert_eq!(
        status[STATUS_FIRST_BAD_PARTICLE], 42,
        "g2p names particle 42"
    );
}

/// Binning: cell of each particle, bin offsets (cells + 1) and sorted indices identical to the
/// CPU's (integers: exact). Grids with one (60 cells), two (455) and three (72 000 > 256²) scan
/// levels; some particles outside the domain (clamped into boundary cells) and one crowded cell
/// (100 particles) to exercise the per-cell sort.
#[test]
fn bin_matches_cpu_twin() {
    let Some(ctx) = test_context() else { return };
    let pass = BinPass::new(&ctx.device);
    let scene = scene_13x7x5();
    for (dims, n) in [([5, 4, 3], 1000), ([13, 7, 5], 3001), ([50, 40, 36], 4099)] {
        let grid = Grid::new(dims, 0.1);
        let cells = grid.cell_count();
        let mut x = positions(&grid, n, 11, 1.5);
        for (i, p) in x.iter_mut().enumerate().skip(3).step_by(n / 100) {
            // A crowd in cell (1, 1, 1), interleaved with the others in particle order.
            *p = Vec3::splat(0.1) + Vec3::new(0.01, 0.02, 0.03) * ((i % 3) as f32 + 1.0);
        }
        let p = params(&scene, &grid, n, 0.0);
        let uniform = params_uniform(&ctx.device, &ctx.queue, &p);
        let s = sets(&ctx, &grid, n);
        write_chunks(&ctx, &s.particles, Positions, &vec4s(&x, 1.0));
        let bindings = pass.bind(&ctx.device, &uniform, &s.particles, &s.scratch);
        let run = || {
            // Dirty the outputs so a pass that skipped them would show.
            write(&ctx, &s.particles.sorted, &vec![u32::MAX; n]);
            write(&ctx, &s.scratch.cell_offset, &vec![u32::MAX; cells + 1]);
            submit(&ctx, |e| pass.record(e, &bindings, n as u32, cells as u32));
            (
                get::<u32>(&ctx, &s.particles.cell_of, n),
                get::<u32>(&ctx, &s.scratch.cell_offset, cells + 1),
                get::<u32>(&ctx, &s.particles.sorted, n),
            )
        };
        let first = run();
        let second = run();
        assert_eq!(first, second, "{dims:?}: binning is not deterministic");

        let mut bins = CellBins::default();
        bin_particles(&grid, &x, &mut bins);
        assert!(
            (0..cells).any(|c| bins.count(c) >= 100),
            "the crowded cell exists"
        );
        let (cell_of, offsets, sorted) = first;
        assert_eq!(cell_of, bins.cell_of, "{dims:?}: cell_of");
        assert_eq!(offsets, bins.offsets, "{dims:?}: offsets");
        assert_eq!(sorted, bins.indices, "{dims:?}: sorted indices");

        // The atomic scatter may happen to come out in order (it does on lavapipe), so check the
        // sort on its own: reversed segments must come back ascending.
        let mut reversed = bins.indices.clone();
        for c in 0..cells {
            reversed[bins.offsets[c] as usize..bins.offsets[c + 1] as usize].reverse();
        }
        write(&ctx, &s.particles.sorted, &reversed);
        submit(&ctx, |e| pass.record_sort(e, &bindings, cells as u32));
        let resorted = get::<u32>(&ctx, &s.particles.sorted, n);
        assert_eq!(resorted, bins.indices, "{dims:?}: per-cell sort");
    }
}

/// P2G, both kernels, without (PIC/FLIP) and with APIC affine vectors. Tolerance: velocities within
/// 1e-5 m/s of the CPU's (|v_p| ≤ 1 m/s, |c_p·(x_f − x_p)| ≲ 0.4 m/s), weights within 1e-5
/// relative. The GPU gathers the same terms in the same order as the CPU's coloured-layer scatter,
/// so the only differences come from FMA contraction (a few ulps per term).
#[test]
fn p2g_matches_cpu_twin() {
    let Some(ctx) = test_context() else { return };
    let pass = P2gPass::new(&ctx.device);
    let mut scene = scene_13x7x5();
    let grid = scene.grid();
    let n = 3001;
    // A few particles just outside the walls: they sit in the boundary cells and still reach faces.
    let x = positions(&grid, n, 21, 0.2);
    let v = vectors(n, 22, 1.0);
    let affine = [0, 1, 2].map(|a| vectors(n, 30 + 3 * a as u64, 2.0));
    let mut bins = CellBins::default();
    bin_particles(&grid, &x, &mut bins);
    let total: usize = (0..3).map(|a| grid.face_count(a)).sum();
    let s = sets(&ctx, &grid, n);
    write_chunks(&ctx, &s.particles, Positions, &vec4s(&x, 1.0));
    write_chunks(&ctx, &s.particles, Velocities, &vec4s(&v, 0.0));
    let flat_affine: Vec<[f32; 4]> = affine.iter().flat_map(|c| vec4s(c, 0.0)).collect();
    write_affine(&ctx, &s.particles, &flat_affine);
    write(&ctx, &s.scratch.cell_offset, &bins.offsets);
    write(&ctx, &s.particles.sorted, &bins.indices);
    for kernel in [Kernel::Linear, Kernel::Quadratic] {
        for transfer in [Transfer::Flip, Transfer::Apic] {
            scene.solver.kernel = kernel;
            scene.solver.transfer = transfer;
            let uniform = params_uniform(&ctx.device, &ctx.queue, &params(&scene, &grid, n, 0.0));
            let bg = pass.bind(&ctx.device, &uniform, &s.particles, &s.field, &s.scratch);
            let run = || {
                write(&ctx, &s.field.velocity, &vec![f32::NAN; total]);
                write(&ctx, &s.field.weight, &vec![f32::NAN; total]);
                submit(&ctx, |e| pass.record(e, &bg, total as u32));
                (
                    get::<f32>(&ctx, &s.field.velocity, total),
                    get::<f32>(&ctx, &s.field.weight, total),
                )
            };
            let (vel, wts) = run();
            let (vel2, wts2) = run();
            let case = format!("{kernel:?} {transfer:?}");
            assert_eq!(
                bits(&vel),
                bits(&vel2),
                "{case}: velocity not deterministic"
            );
            assert_eq!(bits(&wts), bits(&wts2), "{case}: weight not deterministic");

            let mut cpu_v = surge_cpu::field::face_arrays(&grid);
            let mut cpu_w = surge_cpu::field::face_arrays(&grid);
            let particles = surge_cpu::p2g::P2gParticles {
                positions: &x,
                velocities: &v,
                affine: (transfer == Transfer::Apic).then_some(&affine),
            };
            surge_cpu::p2g::particles_to_grid(
                &grid, kernel, particles, &bins, &mut cpu_v, &mut cpu_w,
            );
            let (cpu_v, cpu_w) = (concat(&cpu_v), concat(&cpu_w));
            let (mut dv, mut dw) = (0.0f32, 0.0f32);
            for f in 0..total {
                let ev = (vel[f] - cpu_v[f]).abs();
                let ew = (wts[f] - cpu_w[f]).abs() / cpu_w[f].max(1e-30);
                assert!(
                    ev <= 1e-5,
                    "{case} face {f}: velocity {} vs {}",
                    vel[f],
                    cpu_v[f]
                );
                assert!(
                    ew <= 1e-5 || (cpu_w[f] == 0.0 && wts[f] == 0.0),
                    "{case} face {f}: weight {} vs {}",
                    wts[f],
                    cpu_w[f]
                );
                assert_eq!(wts[f] > 0.0, cpu_w[f] > 0.0, "{case} face {f}: informed");
                dv = dv.max(ev);
                dw = dw.max(if cpu_w[f] > 0.0 { ew } else { 0.0 });
            }
            let informed = wts.iter().filter(|&&w| w > 0.0).count();
            assert!(
                informed * 2 > total,
                "{case}: most faces informed ({informed}/{total})"
            );
            eprintln!("p2g {case}: max |dv| {dv:e} m/s, max rel dw {dw:e}");
        }
    }

    // Chained: the GPU's own bins (BinPass recorded into the same encoder) give the same bits.
    let uniform = params_uniform(&ctx.device, &ctx.queue, &params(&scene, &grid, n, 0.0));
    let bg = pass.bind(&ctx.device, &uniform, &s.particles, &s.field, &s.scratch);
    submit(&ctx, |e| pass.record(e, &bg, total as u32));
    let expected = get::<f32>(&ctx, &s.field.velocity, total);
    let bin = BinPass::new(&ctx.device);
    let bins_bg = bin.bind(&ctx.device, &uniform, &s.particles, &s.scratch);
    write(&ctx, &s.particles.sorted, &vec![0u32; n]);
    write(&ctx, &s.field.velocity, &vec![f32::NAN; total]);
    submit(&ctx, |e| {
        bin.record(e, &bins_bg, n as u32, grid.cell_count() as u32);
        pass.record(e, &bg, total as u32);
    });
    let chained = get::<f32>(&ctx, &s.field.velocity, total);
    assert_eq!(bits(&chained), bits(&expected), "P2G on the GPU's bins");
}

/// G2P: PIC, FLIP blend (0.97) and APIC with both kernels. Tolerance 1e-6 relative to the field's
/// scale (|dv| ≤ 1e-6·(|v_cpu| + 1 m/s); |dc| ≤ 1e-6·(|c_cpu| + 1 m/s / Δx)): the same stencils and
/// sums in the same order, only FMA contraction differs.
#[test]
fn g2p_matches_cpu_twin() {
    let Some(ctx) = test_context() else { return };
    let pass = G2pPass::new(&ctx.device);
    let mut scene = scene_13x7x5();
    let grid = scene.grid();
    let n = 1000;
    let x = positions(&grid, n, 41, 0.3);
    let v = vectors(n, 42, 1.0);
    let velocity = face_noise(&grid, 50, 1.0);
    let velocity_old = face_noise(&grid, 60, 1.0);
    let s = sets(&ctx, &grid, n);
    write_chunks(&ctx, &s.particles, Positions, &vec4s(&x, 1.0));
    write(&ctx, &s.field.velocity, &concat(&velocity));
    write(&ctx, &s.field.velocity_old, &concat(&velocity_old));
    for kernel in [Kernel::Linear, Kernel::Quadratic] {
        for transfer in [Transfer::Pic, Transfer::Flip, Transfer::Apic] {
            scene.solver.kernel = kernel;
            scene.solver.transfer = transfer;
            scene.solver.flip_ratio = 0.97;
            let uniform = params_uniform(&ctx.device, &ctx.queue, &params(&scene, &grid, n, 0.0));
            let bg = pass.bind(&ctx.device, &uniform, &s.particles, &s.field, &s.scratch);
            let run = || {
                write_chunks(&ctx, &s.particles, Velocities, &vec4s(&v, 0.0));
                write_affine(&ctx, &s.particles, &vec![[f32::NAN; 4]; 3 * n]);
                submit(&ctx, |e| pass.record(e, &bg));
                (
                    read_chunks(&ctx, &s.particles, Velocities),
                    read_affine(&ctx, &s.particles),
                )
            };
            let (vel, aff) = run();
            let (vel2, aff2) = run();
            let case = format!("{kernel:?} {transfer:?}");
            assert_eq!(
                bits(vel.as_flattened()),
                bits(vel2.as_flattened()),
                "{case}: velocities not deterministic"
            );
            let apic = transfer == Transfer::Apic;
            if apic {
                assert_eq!(
                    bits(aff.as_flattened()),
                    bits(aff2.as_flattened()),
                    "{case}: affine not deterministic"
                );
            } else {
                assert!(
                    aff.as_flattened().iter().all(|c| c.is_nan()),
                    "{case}: affine untouched without APIC"
                );
            }
            assert!(
                vel.iter().all(|x| x[3] == 0.0),
                "{case}: w of velocities kept"
            );

            let mut cpu_v = v.clone();
            let mut cpu_c = [0, 1, 2].map(|_| vec![Vec3::ZERO; n]);
            let settings = surge_cpu::g2p::G2pSettings {
                transfer,
                flip_ratio: 0.97,
                kernel,
            };
            surge_cpu::g2p::grid_to_particles(
                &grid,
                settings,
                &velocity,
                &velocity_old,
                &x,
                &mut cpu_v,
                apic.then_some(&mut cpu_c),
            );
            let gpu_v = xyz(&vel);
            let mut worst_v = 0.0f32;
            for p in 0..n {
                for a in 0..3 {
                    let d = (gpu_v[p][a] - cpu_v[p][a]).abs();
                    let rel = d / (cpu_v[p][a].abs() + 1.0);
                    worst_v = worst_v.max(rel);
                    assert!(
                        rel <= 1e-6,
                        "{case} particle {p} axis {a}: {} vs {}",
                        gpu_v[p][a],
                        cpu_v[p][a]
                    );
                }
            }
            let mut worst_c = 0.0f32;
            if apic {
                let scale = 1.0 / grid.dx;
                for (a, block) in cpu_c.iter().enumerate() {
                    for p in 0..n {
                        let g = aff[a * n + p];
                        for d in 0..3 {
                            let rel = (g[d] - block[p][d]).abs() / (block[p][d].abs() + scale);
                            worst_c = worst_c.max(rel);
                            assert!(
                                rel <= 1e-6,
                                "{case} particle {p} c[{a}][{d}]: {} vs {}",
                                g[d],
                                block[p][d]
                            );
                        }
                    }
                }
            }
            if apic {
                let big = aff.iter().filter(|c| c[0].abs() > 0.1).count();
                assert!(
                    big * 2 > 3 * n,
                    "{case}: affine vectors are not trivially small"
                );
            }
            eprintln!("g2p {case}: worst rel dv {worst_v:e}, dc {worst_c:e}");
        }
    }
}

/// Chunk limit of the chunked buffer sets below: 16 KiB per particle buffer gives 1024 particles a
/// chunk without APIC (3001 particles: 1024 + 1024 + 953) and 256 with it (11 × 256 + 185).
const CHUNK_BYTES: u64 = 16 << 10;

/// The same sizes as one chunk and split into chunks of [`CHUNK_BYTES`].
fn one_and_chunked(ctx: &GpuContext, grid: &Grid, n: usize, affine: bool) -> (Sets, Sets) {
    let sizes = Sizes::new(grid, n as u64).with_affine(affine);
    let chunked = Sizes {
        chunk_bytes: CHUNK_BYTES,
        ..sizes
    };
    let (one, split) = (sets_of(ctx, sizes), sets_of(ctx, chunked));
    assert_eq!(one.particles.chunks.len(), 1);
    let want = if affine { 12 } else { 3 };
    assert_eq!(
        split.particles.chunks.len(),
        want,
        "chunks (affine {affine})"
    );
    let last = split.particles.chunks.last().expect("a chunk");
    assert_ne!(last.count % 256, 0, "the last chunk is partial");
    (one, split)
}

/// Advection and G2P, each alone on the same input, give the same bits split into chunks as in one
/// chunk (every particle's arithmetic is its own; only the buffers it lives in differ), and a NaN
/// is reported by its global particle index.
#[test]
fn chunked_advect_and_g2p_are_bit_identical_to_one_chunk() {
    let Some(ctx) = test_context() else { return };
    let mut scene = scene_13x7x5();
    let grid = scene.grid();
    let n = 3001;
    let x = vec4s(&positions(&grid, n, 71, 0.3), 1.0);
    let v = vec4s(&vectors(n, 72, 1.0), 0.0);
    let velocity = concat(&face_noise(&grid, 73, 2.0));
    let velocity_old = concat(&face_noise(&grid, 74, 2.0));
    let advect = AdvectPass::new(&ctx.device);
    let g2p = G2pPass::new(&ctx.device);
    for affine in [false, true] {
        let (one, split) = one_and_chunked(&ctx, &grid, n, affine);
        for s in [&one, &split] {
            write(&ctx, &s.field.velocity, &velocity);
            write(&ctx, &s.field.velocity_old, &velocity_old);
        }
        // Advection, with NaNs at particles 2500 and 2100 (in the third and a later chunk).
        let mut bad_x = x.clone();
        bad_x[2500][1] = f32::NAN;
        bad_x[2100][0] = f32::NAN;
        let uniform = params_uniform(&ctx.device, &ctx.queue, &params(&scene, &grid, n, 0.03));
        let mut results = Vec::new();
        for s in [&one, &split] {
            reset_status(&ctx, s);
            let bg = advect.bind(&ctx.device, &uniform, &s.particles, &s.field, &s.scratch);
            write_chunks(&ctx, &s.particles, Positions, &bad_x);
            submit(&ctx, |e| advect.record(e, &bg));
            let status: Vec<u32> = get(&ctx, &s.scratch.status, STATUS_WORDS as usize);
            assert_eq!(status[STATUS_NAN_VELOCITY], 1, "advect flags the NaN");
            assert_eq!(
                status[STATUS_FIRST_BAD_PARTICLE], 2100,
                "by its global index"
            );
            results.push(read_chunks(&ctx, &s.particles, Positions));
        }
        assert_eq!(
            bits(results[0].as_flattened()),
            bits(results[1].as_flattened()),
            "advect: chunked positions differ (affine {affine})"
        );
        let moved = (0..n).filter(|&p| results[0][p][0] != x[p][0]).count();
        assert!(moved > n / 2, "advection moved the particles ({moved})");

        // G2P for every transfer this buffer set supports, both kernels.
        let transfers: &[Transfer] = if affine {
            &[Transfer::Apic]
        } else {
            &[Transfer::Pic, Transfer::Flip]
        };
        for kernel in [Kernel::Linear, Kernel::Quadratic] {
            for &transfer in transfers {
                scene.solver.kernel = kernel;
                scene.solver.transfer = transfer;
                scene.solver.flip_ratio = 0.97;
                let uniform =
                    params_uniform(&ctx.device, &ctx.queue, &params(&scene, &grid, n, 0.0));
                let mut results = Vec::new();
                for s in [&one, &split] {
                    reset_status(&ctx, s);
                    let bg = g2p.bind(&ctx.device, &uniform, &s.particles, &s.field, &s.scratch);
                    write_chunks(&ctx, &s.particles, Positions, &x);
                    write_chunks(&ctx, &s.particles, Velocities, &v);
                    submit(&ctx, |e| g2p.record(e, &bg));
                    let status: Vec<u32> = get(&ctx, &s.scratch.status, STATUS_WORDS as usize);
                    assert_eq!(status[STATUS_NAN_VELOCITY], 0);
                    let affine = if affine {
                        read_affine(&ctx, &s.particles)
                    } else {
                        Vec::new()
                    };
                    results.push((read_chunks(&ctx, &s.particles, Velocities), affine));
                }
                let case = format!("g2p {kernel:?} {transfer:?}");
                assert_eq!(
                    bits(results[0].0.as_flattened()),
                    bits(results[1].0.as_flattened()),
                    "{case}: chunked velocities differ"
                );
                assert_eq!(
                    bits(results[0].1.as_flattened()),
                    bits(results[1].1.as_flattened()),
                    "{case}: chunked affine vectors differ"
                );
                if affine {
                    assert_eq!(results[0].1.len(), 3 * n);
                    assert!(results[0].1.iter().any(|c| c[0].abs() > 0.1), "{case}");
                }
            }
        }
    }
}

/// Binning counts chunk by chunk into global arrays: cell_of, offsets and sorted indices equal the
/// one-chunk result (integers: exact), and the CPU's.
#[test]
fn chunked_bin_matches_one_chunk() {
    let Some(ctx) = test_context() else { return };
    let pass = BinPass::new(&ctx.device);
    let scene = scene_13x7x5();
    let grid = scene.grid();
    let n = 3001;
    let cells = grid.cell_count();
    let x = positions(&grid, n, 81, 1.0);
    let uniform = params_uniform(&ctx.device, &ctx.queue, &params(&scene, &grid, n, 0.0));
    let (one, split) = one_and_chunked(&ctx, &grid, n, true);
    let mut results = Vec::new();
    for s in [&one, &split] {
        write_chunks(&ctx, &s.particles, Positions, &vec4s(&x, 1.0));
        write(&ctx, &s.particles.sorted, &vec![u32::MAX; n]);
        let bindings = pass.bind(&ctx.device, &uniform, &s.particles, &s.scratch);
        submit(&ctx, |e| pass.record(e, &bindings, n as u32, cells as u32));
        results.push((
            get::<u32>(&ctx, &s.particles.cell_of, n),
            get::<u32>(&ctx, &s.scratch.cell_offset, cells + 1),
            get::<u32>(&ctx, &s.particles.sorted, n),
        ));
    }
    assert_eq!(results[0], results[1], "chunked binning differs");
    let mut bins = CellBins::default();
    bin_particles(&grid, &x, &mut bins);
    assert_eq!(results[1].0, bins.cell_of);
    assert_eq!(results[1].1, bins.offsets);
    assert_eq!(results[1].2, bins.indices);
}

/// P2G over chunks (running sums in the face buffers, the last chunk divides) against one chunk and
/// the CPU, both kernels, FLIP and APIC. Tolerance as in `p2g_matches_cpu_twin`: velocities within
/// 1e-5 m/s, weights within 1e-5 relative. The chunked gather adds the same terms (a face sees at
/// most 4³ cells of ~7 particles here, m ≲ 450 terms), grouped chunk by chunk instead of in the
/// CPU's order; regrouping a sum of m terms moves it by ~√m·ε relative typically (ε = 6e-8:
/// ~1e-6) and by (m − 1)·ε at worst. Measured on lavapipe: ≤ 7e-7 m/s and 8e-7 relative.
#[test]
fn chunked_p2g_matches_one_chunk_and_cpu() {
    let Some(ctx) = test_context() else { return };
    let pass = P2gPass::new(&ctx.device);
    let mut scene = scene_13x7x5();
    let grid = scene.grid();
    let n = 3001;
    let total: usize = (0..3).map(|a| grid.face_count(a)).sum();
    let x = positions(&grid, n, 91, 0.2);
    let v = vectors(n, 92, 1.0);
    let affine = [0, 1, 2].map(|a| vectors(n, 93 + 3 * a as u64, 2.0));
    let flat_affine: Vec<[f32; 4]> = affine.iter().flat_map(|c| vec4s(c, 0.0)).collect();
    let mut bins = CellBins::default();
    bin_particles(&grid, &x, &mut bins);
    for transfer in [Transfer::Flip, Transfer::Apic] {
        let apic = transfer == Transfer::Apic;
        let (one, split) = one_and_chunked(&ctx, &grid, n, apic);
        for s in [&one, &split] {
            write_chunks(&ctx, &s.particles, Positions, &vec4s(&x, 1.0));
            write_chunks(&ctx, &s.particles, Velocities, &vec4s(&v, 0.0));
            if apic {
                write_affine(&ctx, &s.particles, &flat_affine);
            }
            write(&ctx, &s.scratch.cell_offset, &bins.offsets);
            write(&ctx, &s.particles.sorted, &bins.indices);
        }
        for kernel in [Kernel::Linear, Kernel::Quadratic] {
            scene.solver.kernel = kernel;
            scene.solver.transfer = transfer;
            let case = format!("{kernel:?} {transfer:?}");
            let uniform = params_uniform(&ctx.device, &ctx.queue, &params(&scene, &grid, n, 0.0));
            let run = |s: &Sets| {
                let bg = pass.bind(&ctx.device, &uniform, &s.particles, &s.field, &s.scratch);
                write(&ctx, &s.field.velocity, &vec![f32::NAN; total]);
                write(&ctx, &s.field.weight, &vec![f32::NAN; total]);
                submit(&ctx, |e| pass.record(e, &bg, total as u32));
                (
                    get::<f32>(&ctx, &s.field.velocity, total),
                    get::<f32>(&ctx, &s.field.weight, total),
                )
            };
            let (v1, w1) = run(&one);
            let (vc, wc) = run(&split);
            let (vc2, wc2) = run(&split);
            assert_eq!(
                bits(&vc),
                bits(&vc2),
                "{case}: chunked P2G not deterministic"
            );
            assert_eq!(
                bits(&wc),
                bits(&wc2),
                "{case}: chunked P2G not deterministic"
            );

            let mut cpu_v = surge_cpu::field::face_arrays(&grid);
            let mut cpu_w = surge_cpu::field::face_arrays(&grid);
            let particles = surge_cpu::p2g::P2gParticles {
                positions: &x,
                velocities: &v,
                affine: apic.then_some(&affine),
            };
            surge_cpu::p2g::particles_to_grid(
                &grid, kernel, particles, &bins, &mut cpu_v, &mut cpu_w,
            );
            let (cpu_v, cpu_w) = (concat(&cpu_v), concat(&cpu_w));
            let (mut dv, mut dw, mut differ) = (0.0f32, 0.0f32, 0);
            for f in 0..total {
                for (name, rv, rw) in [("one chunk", v1[f], w1[f]), ("cpu", cpu_v[f], cpu_w[f])] {
                    let ev = (vc[f] - rv).abs();
                    let ew = (wc[f] - rw).abs() / rw.max(1e-30);
                    assert!(
                        ev <= 1e-5,
                        "{case} face {f}: velocity {} vs {name} {rv}",
                        vc[f]
                    );
                    assert!(
                        ew <= 1e-5 || (rw == 0.0 && wc[f] == 0.0),
                        "{case} face {f}: weight {} vs {name} {rw}",
                        wc[f]
                    );
                    assert_eq!(wc[f] > 0.0, rw > 0.0, "{case} face {f}: informed");
                }
                dv = dv.max((vc[f] - v1[f]).abs());
                dw = dw.max(if w1[f] > 0.0 {
                    (wc[f] - w1[f]).abs() / w1[f]
                } else {
                    0.0
                });
                differ += usize::from(vc[f].to_bits() != v1[f].to_bits());
            }
            let informed = wc.iter().filter(|&&w| w > 0.0).count();
            assert!(informed * 2 > total, "{case}: most faces informed");
            eprintln!(
                "chunked p2g {case}: max |dv| {dv:e} m/s, max rel dw {dw:e} vs one chunk ({differ}/{total} faces not bit-equal)"
            );
        }
    }
}

/// The CFL reduction over chunks: the same max speed bits as one chunk (max is exact in any order),
/// equal to the CPU's up to the rounding of `length`, and a NaN named by its global index.
#[test]
fn chunked_max_speed_matches_one_chunk() {
    let Some(ctx) = test_context() else { return };
    let pass = MaxSpeedPass::new(&ctx.device);
    let scene = scene_13x7x5();
    let grid = scene.grid();
    let n = 3001;
    let mut v = vectors(n, 101, 1.0);
    v[2900] = Vec3::new(3.0, -4.0, 12.0); // |v| = 13 m/s, in the last chunk
    let uniform = params_uniform(&ctx.device, &ctx.queue, &params(&scene, &grid, n, 0.0));
    let (one, split) = one_and_chunked(&ctx, &grid, n, false);
    let mut speeds = Vec::new();
    for s in [&one, &split] {
        reset_status(&ctx, s);
        write_chunks(&ctx, &s.particles, Velocities, &vec4s(&v, 0.0));
        let bg = pass.bind(&ctx.device, &uniform, &s.particles, &s.scratch);
        submit(&ctx, |e| pass.record(e, &bg));
        let status: Vec<u32> = get(&ctx, &s.scratch.status, STATUS_WORDS as usize);
        assert_eq!(status[STATUS_NAN_VELOCITY], 0);
        speeds.push(status[STATUS_MAX_SPEED]);
    }
    assert_eq!(speeds[0], speeds[1], "chunked max speed differs");
    let speed = f32::from_bits(speeds[1]);
    assert!((speed - 13.0).abs() <= 13.0 * 1e-6, "max speed {speed}");

    let mut bad = v.clone();
    bad[2222] = Vec3::new(f32::NAN, 0.0, 0.0);
    bad[2900] = Vec3::new(0.0, f32::INFINITY, 0.0);
    reset_status(&ctx, &split);
    write_chunks(&ctx, &split.particles, Velocities, &vec4s(&bad, 0.0));
    let bg = pass.bind(&ctx.device, &uniform, &split.particles, &split.scratch);
    submit(&ctx, |e| pass.record(e, &bg));
    let status: Vec<u32> = get(&ctx, &split.scratch.status, STATUS_WORDS as usize);
    assert_eq!(status[STATUS_NAN_VELOCITY], 1);
    assert_eq!(
        status[STATUS_FIRST_BAD_PARTICLE], 2222,
        "by its global index"
    );
}
