//! Particle reordering by cell: the reorder and restore kernels against plain
//! permutations, the bin sort keyed by original id, and whole runs with reordering on and off.
//!
//! The contract: reordering changes where particles are stored (slots in cell order), never the
//! results, and never the order frames list particles in (the original order, so that particle i
//! of every frame is the same particle). Because the bins are sorted by original id, P2G adds each
//! face's terms in the same order either way, so runs with and without reordering are compared
//! for exact (bitwise) equality, not within a tolerance.
//!
//! Run: `cargo test --release -p surge-gpu --test gpu_reorder -- --nocapture`.

use glam::Vec3;
use surge_core::{FrameStats, Grid, Kernel, Scene, Transfer};
use surge_gpu::buffers::{ParticleBuffers, STATUS_WORDS, ScratchBuffers, Sizes};
use surge_gpu::passes::advect::AdvectPass;
use surge_gpu::passes::bin::BinPass;
use surge_gpu::passes::reorder::ReorderPass;
use surge_gpu::readback::{FrameData, FrameRing};
use surge_gpu::testing::{
    bits, params_uniform, read, small_dam_break, test_context, test_context_with_buffer_limits,
};
use surge_gpu::{GpuContext, GpuSimulation};

/// Status word indices (shaders/shared/common.wgsl).
const STATUS_NAN_VELOCITY: usize = 0;
const STATUS_FIRST_BAD_PARTICLE: usize = 2;

/// A dam break on 13 × 11 × 7 cells of 2.5 cm with a 6 × 8 × 7-cell column: 2688 particles
/// (10.5 workgroups).
fn scene(transfer: Transfer, kernel: Kernel) -> Scene {
    let mut s = small_dam_break();
    s.solver.transfer = transfer;
    s.solver.kernel = kernel;
    s
}

/// A deterministic permutation of 0..n (indices sorted by a hash of themselves).
fn permutation(n: usize, seed: u64) -> Vec<u32> {
    let mut p: Vec<u32> = (0..n as u32).collect();
    p.sort_by_key(|&i| {
        (
            surge_cpu::seed::jitter(seed, u64::from(i), 0, 0).to_bits(),
            i,
        )
    });
    p
}

/// The scene's seeded particles in a shuffled order (so that the first reorder moves nearly all
/// of them), with zero velocities.
fn shuffled(scene: &Scene) -> (Vec<Vec3>, Vec<Vec3>) {
    let seeded = surge_cpu::seed::seed_particles(scene);
    let order = permutation(seeded.len(), 99);
    let x = order
        .iter()
        .map(|&i| seeded[i as usize])
        .collect::<Vec<_>>();
    (x, vec![Vec3::ZERO; seeded.len()])
}

/// A run's frames as the ring delivered them, and their statistics.
struct Run {
    sim: GpuSimulation,
    frames: Vec<FrameData>,
    stats: Vec<FrameStats>,
}

/// `frames` frames of `scene` from `start` (world metres, m/s) with reordering on or off, every
/// frame through a frame ring. Also checks that `read_particles` lists the particles as the ring
/// does, and that frame 0 (before any step) is `start` exactly.
fn run(
    ctx: &GpuContext,
    scene: &Scene,
    start: &(Vec<Vec3>, Vec<Vec3>),
    reorder: bool,
    frames: u32,
) -> Run {
    let (device, queue) = (&ctx.device, &ctx.queue);
    let mut sim =
        GpuSimulation::from_particles(device, queue, scene, &start.0, &start.1).expect("sim");
    sim.set_reorder(reorder);
    assert_eq!(sim.reorders(), reorder, "one chunk: reorders as set");
    let (x0, v0) = sim.read_particles(device, queue).expect("read");
    assert_eq!(bits(&x0), bits(&start.0), "frame 0 positions are the input");
    assert_eq!(
        bits(&v0),
        bits(&start.1),
        "frame 0 velocities are the input"
    );
    let mut ring = FrameRing::new(device, sim.particles(), 2);
    let mut out = Run {
        sim,
        frames: Vec::new(),
        stats: Vec::new(),
    };
    for frame in 1..=frames {
        let stats = out
            .sim
            .frame(device, queue, Some(&mut ring))
            .expect("stable");
        let mut got = ring.finish(device).expect("ring");
        assert_eq!(got.len(), 1, "one frame in the ring");
        let data = got.remove(0);
        assert_eq!(data.frame, frame);
        let (x, v) = out.sim.read_particles(device, queue).expect("read");
        assert_eq!(bits(&data.positions), bits(&x), "ring = read_particles");
        assert_eq!(bits(&data.velocities), bits(&v), "ring = read_particles");
        out.frames.push(data);
        out.stats.push(stats);
    }
    out
}

/// Asserts two runs' frames and statistics are the same to the bit.
fn assert_same(case: &str, a: &Run, b: &Run) {
    assert_eq!(a.frames.len(), b.frames.len());
    for (fa, fb) in a.frames.iter().zip(&b.frames) {
        let f = fa.frame;
        assert_eq!(
            fa.positions.len(),
            fb.positions.len(),
            "{case} frame {f}: count"
        );
        assert_eq!(
            bits(&fa.positions),
            bits(&fb.positions),
            "{case} frame {f}: positions"
        );
        assert_eq!(
            bits(&fa.velocities),
            bits(&fb.velocities),
            "{case} frame {f}: velocities"
        );
    }
    for (sa, sb) in a.stats.iter().zip(&b.stats) {
        let f = sa.frame;
        assert_eq!(sa.substeps, sb.substeps, "{case} frame {f}: substeps");
        assert_eq!(sa.particles, sb.particles, "{case} frame {f}: particles");
        assert_eq!(
            sa.max_speed.to_bits(),
            sb.max_speed.to_bits(),
            "{case} frame {f}"
        );
        assert_eq!(
            sa.max_divergence.to_bits(),
            sb.max_divergence.to_bits(),
            "{case} frame {f}"
        );
        assert_eq!(
            sa.pressure_iterations, sb.pressure_iterations,
            "{case} frame {f}"
        );
        assert_eq!(
            sa.pressure_residual.to_bits(),
            sb.pressure_residual.to_bits(),
            "{case} frame {f}"
        );
    }
}

/// How many slots hold another particle than their own (ids[i] ≠ i).
fn moved(ids: &[u32]) -> usize {
    ids.iter()
        .enumerate()
        .filter(|&(i, &id)| id as usize != i)
        .count()
}

/// Reordered and not reordered: three frames of the dam break, FLIP and APIC with both kernels,
/// from the seeded order and from a shuffled one. Frames (in the original order), particle counts
/// and statistics are equal to the bit: the reorder moves values without arithmetic, the bin sort
/// keys on the original id, so P2G adds each face's terms in the same order (a float tolerance
/// would be needed only if it did not); every other pass is per particle or per cell.
#[test]
fn reordered_run_equals_run_without_reorder() {
    let Some(ctx) = test_context() else { return };
    let cases = [
        (Transfer::Flip, Kernel::Linear),
        (Transfer::Flip, Kernel::Quadratic),
        (Transfer::Apic, Kernel::Linear),
        (Transfer::Apic, Kernel::Quadratic),
    ];
    for (transfer, kernel) in cases {
        let scene = scene(transfer, kernel);
        let seeded = surge_cpu::seed::seed_particles(&scene);
        let n = seeded.len();
        assert_eq!(n, 2688, "particles");
        let starts = [
            ("seeded", (seeded.clone(), vec![Vec3::ZERO; n])),
            ("shuffled", shuffled(&scene)),
        ];
        for (order, start) in &starts {
            let case = format!("{transfer:?} {kernel:?} {order}");
            let on = run(&ctx, &scene, start, true, 3);
            let off = run(&ctx, &scene, start, false, 3);
            assert_same(&case, &on, &off);
            let ids_on = on.sim.read_ids(&ctx.device, &ctx.queue).expect("ids");
            let ids_off = off.sim.read_ids(&ctx.device, &ctx.queue).expect("ids");
            assert_eq!(moved(&ids_off), 0, "{case}: off, nothing moves");
            // The particles did move among the slots (from the seeded order too: they cross
            // cells as the column collapses), so the equality above tested a real permutation.
            let m = moved(&ids_on);
            assert!(m > n / 100, "{case}: only {m} particles moved slots");
            let speed = on.stats.last().map_or(0.0, |s| s.max_speed);
            assert!(speed > 0.3, "{case}: the column collapses ({speed} m/s)");
            eprintln!(
                "{case}: {} substeps, {m} of {n} particles out of their slots, max speed {speed:.3} m/s: equal",
                on.stats.iter().map(|s| s.substeps).sum::<u32>()
            );
        }
    }
}

/// Two reordered runs give byte-identical frames, statistics and ids.
#[test]
fn reordered_runs_are_deterministic() {
    let Some(ctx) = test_context() else { return };
    for transfer in [Transfer::Flip, Transfer::Apic] {
        let scene = scene(transfer, Kernel::Quadratic);
        let start = shuffled(&scene);
        let a = run(&ctx, &scene, &start, true, 3);
        let b = run(&ctx, &scene, &start, true, 3);
        let case = format!("{transfer:?} twice");
        assert_same(&case, &a, &b);
        let ids_a = a.sim.read_ids(&ctx.device, &ctx.queue).expect("ids");
        let ids_b = b.sim.read_ids(&ctx.device, &ctx.queue).expect("ids");
        assert_eq!(ids_a, ids_b, "{case}: ids");
    }
}

/// Cell of a world position, as `bin_count.wgsl` computes it.
fn cell_of(grid: &Grid, x: Vec3) -> usize {
    let c: [usize; 3] =
        std::array::from_fn(|a| ((x[a] / grid.dx).floor().max(0.0) as usize).min(grid.dims[a] - 1));
    grid.cell_index(c[0], c[1], c[2])
}

/// After several substeps the ids are a permutation of 0..n and the slots are in cell order
/// (cells ascending, within a cell original ids ascending: the stable order); the slot data are
/// the frame's particles moved by that permutation.
#[test]
fn ids_are_a_permutation_and_slots_are_in_cell_order() {
    let Some(ctx) = test_context() else { return };
    let mut scene = scene(Transfer::Apic, Kernel::Linear);
    // The volume correction moves particles before G2P, past the last binning; this checks the
    // binning's order, so positions must change only in advection.
    scene.physics.volume_correction = 0.0;
    let grid = scene.grid();
    let start = shuffled(&scene);
    let r = run(&ctx, &scene, &start, true, 2);
    let substeps: u32 = r.stats.iter().map(|s| s.substeps).sum();
    assert!(substeps >= 4, "{substeps} substeps");
    let ids = r.sim.read_ids(&ctx.device, &ctx.queue).expect("ids");
    let n = ids.len();
    let mut seen = vec![false; n];
    for &id in &ids {
        assert!((id as usize) < n, "id {id} beyond {n}");
        assert!(!seen[id as usize], "id {id} twice");
        seen[id as usize] = true;
    }
    let (x, v) = r.sim.read_slots(&ctx.device, &ctx.queue).expect("slots");
    let frame = r.frames.last().expect("a frame");
    for (slot, &id) in ids.iter().enumerate() {
        assert_eq!(x[slot], frame.positions[id as usize], "slot {slot}");
        assert_eq!(v[slot], frame.velocities[id as usize], "slot {slot}");
    }
    // Positions change only in advection (the volume correction is off), before the last binning:
    // the slots are in that binning's order.
    let key = |slot: usize| (cell_of(&grid, x[slot]), ids[slot]);
    for slot in 1..n {
        assert!(
            key(slot - 1) < key(slot),
            "slots {} and {slot} out of cell order: {:?} then {:?}",
            slot - 1,
            key(slot - 1),
            key(slot)
        );
    }
    assert!(moved(&ids) > n / 2, "the shuffled start was reordered");
}

/// Frame output restores the original order exactly: with no gravity nothing moves, so after two
/// frames of reordering a shuffled start, every frame still lists the input positions to the bit,
/// while the slots hold them in cell order.
#[test]
fn frames_list_particles_in_their_original_order() {
    let Some(ctx) = test_context() else { return };
    let mut scene = scene(Transfer::Flip, Kernel::Linear);
    scene.physics.gravity = [0.0; 3];
    let start = shuffled(&scene);
    let r = run(&ctx, &scene, &start, true, 2);
    for f in &r.frames {
        assert_eq!(
            bits(&f.positions),
            bits(&start.0),
            "frame {}: positions",
            f.frame
        );
        assert!(
            f.velocities.iter().all(|v| *v == Vec3::ZERO),
            "frame {}",
            f.frame
        );
    }
    let (slots, _) = r.sim.read_slots(&ctx.device, &ctx.queue).expect("slots");
    let ids = r.sim.read_ids(&ctx.device, &ctx.queue).expect("ids");
    assert!(moved(&ids) > slots.len() / 2, "the slots were reordered");
    assert_ne!(
        bits(&slots),
        bits(&start.0),
        "the slots are not in the input order"
    );
}

/// Several chunks: no spare set, nothing reordered, frames copied from the slots as they are.
#[test]
fn no_reorder_with_several_chunks() {
    let Some(ctx) = test_context_with_buffer_limits(16 << 10, 384 << 10) else {
        return;
    };
    let scene = scene(Transfer::Flip, Kernel::Linear);
    let (device, queue) = (&ctx.device, &ctx.queue);
    let mut sim = GpuSimulation::new(device, queue, &scene).expect("sim");
    assert!(sim.particles().len() > 1, "16 KiB bindings: several chunks");
    assert!(sim.particle_buffers().spare.is_none(), "no spare set");
    assert!(!sim.reorders(), "several chunks: no reorder");
    let mut ring = FrameRing::new(device, sim.particles(), 1);
    sim.frame(device, queue, Some(&mut ring)).expect("stable");
    let ids = sim.read_ids(device, queue).expect("ids");
    assert_eq!(moved(&ids), 0, "ids stay the identity");
    let data = ring.finish(device).expect("ring").remove(0);
    let (x, _) = sim.read_slots(device, queue).expect("slots");
    assert_eq!(
        bits(&data.positions),
        bits(&x),
        "frames copy the slots as they are"
    );
}

/// A plain-Rust twin of `reorder.wgsl` and `reorder_affine.wgsl`: dst[i] = src[sorted[i]] (per
/// block of n for the affine vectors).
fn gather<T: Copy>(src: &[T], sorted: &[u32], blocks: usize) -> Vec<T> {
    let n = sorted.len();
    (0..blocks * n)
        .map(|k| src[(k / n) * n + sorted[k % n] as usize])
        .collect()
}

/// A plain-Rust twin of `reorder_restore.wgsl`: out[ids[p]] = src[p].
fn scatter<T: Copy + Default>(src: &[T], ids: &[u32]) -> Vec<T> {
    let mut out = vec![T::default(); src.len()];
    for (p, &id) in ids.iter().enumerate() {
        out[id as usize] = src[p];
    }
    out
}

fn words(n: usize, seed: u64) -> Vec<[f32; 4]> {
    (0..n as u64)
        .map(|i| std::array::from_fn(|a| surge_cpu::seed::jitter(seed, i, 0, a as u32)))
        .collect()
}

fn get<T: bytemuck::Pod>(ctx: &GpuContext, buffer: &wgpu::Buffer, n: usize) -> Vec<T> {
    read(&ctx.device, &ctx.queue, buffer, n).expect("readback")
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

/// The reorder and restore kernels equal their twins exactly on random data and a random `sorted`
/// (awkward counts; APIC moves the three affine blocks, FLIP leaves the stand-in alone); `sorted`
/// is left as the identity; restore after reorder gives back the data before it.
#[test]
fn reorder_kernels_match_twins() {
    let Some(ctx) = test_context() else { return };
    let grid = Grid::new([5, 4, 3], 0.1);
    for (n, transfer) in [
        (1037usize, Transfer::Apic),
        (70_001, Transfer::Flip),
        (1, Transfer::Apic),
    ] {
        let apic = transfer == Transfer::Apic;
        let case = format!("{n} particles {transfer:?}");
        let mut scene = Scene::dam_break();
        scene.solver.transfer = transfer;
        let params = surge_gpu::gpu_params(&scene, &grid, n as u32, 0.01);
        let uniform = params_uniform(&ctx.device, &ctx.queue, &params);
        let sizes = Sizes::new(&grid, n as u64).with_affine(apic);
        let p = ParticleBuffers::new(&ctx.device, &sizes);
        let [chunk] = p.chunks.as_slice() else {
            panic!("{case}: one chunk")
        };
        let spare = p.spare.as_ref().expect("one chunk: a spare set");
        assert_eq!(
            get::<u32>(&ctx, &p.ids, n),
            (0..n as u32).collect::<Vec<_>>(),
            "{case}: ids start as the identity"
        );
        let (x, v, c) = (words(n, 1), words(n, 2), words(3 * n, 3));
        let ids = permutation(n, 4);
        let sorted = permutation(n, 5);
        write(&ctx, &chunk.positions, &x);
        write(&ctx, &chunk.velocities, &v);
        if apic {
            write(&ctx, &chunk.affine, &c);
        }
        write(&ctx, &p.ids, &ids);
        write(&ctx, &p.sorted, &sorted);
        let pass = ReorderPass::new(&ctx.device);
        let b = pass
            .bind(&ctx.device, &uniform, &p, apic)
            .expect("bindings");
        submit(&ctx, |e| pass.record(e, &b));
        let gx: Vec<[f32; 4]> = get(&ctx, &chunk.positions, n);
        assert_eq!(gx, gather(&x, &sorted, 1), "{case}: positions");
        assert_eq!(
            get::<[f32; 4]>(&ctx, &chunk.velocities, n),
            gather(&v, &sorted, 1),
            "{case}: velocities"
        );
        let new_ids: Vec<u32> = get(&ctx, &p.ids, n);
        assert_eq!(new_ids, gather(&ids, &sorted, 1), "{case}: ids");
        if apic {
            assert_eq!(
                get::<[f32; 4]>(&ctx, &chunk.affine, 3 * n),
                gather(&c, &sorted, 3),
                "{case}: affine"
            );
        } else {
            assert_eq!(chunk.affine.size(), 16, "{case}: stand-in");
        }
        assert_eq!(
            get::<u32>(&ctx, &p.sorted, n),
            (0..n as u32).collect::<Vec<_>>(),
            "{case}: sorted is the identity"
        );

        submit(&ctx, |e| pass.record_restore(e, &b));
        let rx: Vec<[f32; 4]> = get(&ctx, &spare.positions, n);
        let rv: Vec<[f32; 4]> = get(&ctx, &spare.velocities, n);
        assert_eq!(rx, scatter(&gx, &new_ids), "{case}: restore twin");
        // ids[sorted[i]] moved with the particle x[sorted[i]]: restoring puts x[q] at ids[q].
        assert_eq!(rx, scatter(&x, &ids), "{case}: restored positions");
        assert_eq!(rv, scatter(&v, &ids), "{case}: restored velocities");
        assert_eq!(
            get::<[f32; 4]>(&ctx, &chunk.positions, n),
            gx,
            "{case}: restore leaves the slots"
        );
    }
}

/// The bin sort orders every bin by original id: with a permuted `ids` each bin lists its slots
/// by ascending ids[slot] (exact), the same slots as a stable sort by cell; and a NaN found by
/// advection is reported by the particle's original id, not its slot.
#[test]
fn bins_are_sorted_by_original_id_and_status_names_original_ids() {
    let Some(ctx) = test_context() else { return };
    let grid = Grid::new([7, 5, 3], 0.1);
    let n = 3001;
    let mut scene = Scene::dam_break();
    scene.domain.size = [0.7, 0.5, 0.3];
    scene.domain.cell_size = 0.1;
    let params = surge_gpu::gpu_params(&scene, &grid, n as u32, 0.01);
    let uniform = params_uniform(&ctx.device, &ctx.queue, &params);
    let sizes = Sizes::new(&grid, n as u64);
    let p = ParticleBuffers::new(&ctx.device, &sizes);
    let scratch = ScratchBuffers::new(&ctx.device, &sizes);
    let field = surge_gpu::buffers::FieldBuffers::new(&ctx.device, &sizes);
    let ext = grid.extent();
    let mut x: Vec<[f32; 4]> = words(n, 7)
        .iter()
        .map(|w| [w[0] * ext[0], w[1] * ext[1], w[2] * ext[2], 1.0])
        .collect();
    let ids = permutation(n, 8);
    write(&ctx, &p.chunks[0].positions, &x);
    write(&ctx, &p.ids, &ids);
    let bin = BinPass::new(&ctx.device);
    let b = bin.bind(&ctx.device, &uniform, &p, &scratch);
    submit(&ctx, |e| {
        bin.record(e, &b, n as u32, grid.cell_count() as u32)
    });
    let sorted: Vec<u32> = get(&ctx, &p.sorted, n);
    let mut want: Vec<u32> = (0..n as u32).collect();
    let cell = |s: u32| {
        let w = x[s as usize];
        cell_of(&grid, Vec3::new(w[0], w[1], w[2]))
    };
    want.sort_by_key(|&s| (cell(s), ids[s as usize]));
    assert_eq!(sorted, want, "bins by cell, then original id");

    // A NaN in slot 100 (original id ids[100]) and in slot 2000: the smaller original id is named.
    for slot in [100, 2000] {
        x[slot][0] = f32::NAN;
    }
    write(&ctx, &p.chunks[0].positions, &x);
    let mut status = [0u32; STATUS_WORDS as usize];
    status[STATUS_FIRST_BAD_PARTICLE] = u32::MAX;
    write(&ctx, &scratch.status, &status);
    let advect = AdvectPass::new(&ctx.device);
    let g = advect.bind(&ctx.device, &uniform, &p, &field, &scratch);
    submit(&ctx, |e| advect.record(e, &g));
    let status: Vec<u32> = get(&ctx, &scratch.status, STATUS_WORDS as usize);
    assert_eq!(status[STATUS_NAN_VELOCITY], 1, "NaN flagged");
    assert_eq!(
        status[STATUS_FIRST_BAD_PARTICLE],
        ids[100].min(ids[2000]),
        "named by original id (slots 100 and 2000 hold {} and {})",
        ids[100],
        ids[2000]
    );
}
